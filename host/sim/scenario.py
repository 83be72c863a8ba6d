"""The simulated world, as a scenario file describes it (JSON under host/sim/scenarios/).

A scenario fixes everything that does not change between sessions of one
study: the room, the arena, where the WAP and the reference nodes stand, the
robot, the radio and camera parameters, and one entry per recording "day"
(a furniture layout: its own shadowing field, multipath and obstacles).
Unknown keys are errors, so a typo cannot silently fall back to a default.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields, is_dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar, get_type_hints

from host.core.defaults import NODE_SAMPLE_PERIOD_S
from host.core.errors import WifiDistanceError
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET, ROLES

FIRST_EXTRA_TARGET_ID = 5


class ScenarioError(WifiDistanceError, ValueError):
    """A scenario file that cannot be read or describes an impossible world."""


@dataclass(frozen=True)
class Rect:
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @property
    def width(self) -> float:
        return self.x_max - self.x_min

    @property
    def depth(self) -> float:
        return self.y_max - self.y_min

    def contains(self, other: Rect) -> bool:
        return (self.x_min <= other.x_min and other.x_max <= self.x_max
                and self.y_min <= other.y_min and other.y_max <= self.y_max)


@dataclass(frozen=True)
class NodeSpec:
    node_id: int
    role: str
    x_m: float | None = None
    y_m: float | None = None
    # The board's level against the path-loss law (chip, antenna, how it is mounted), dB;
    # None: drawn from the hardware seed with chip_offset_sigma_db.
    offset_db: float | None = None

    @property
    def position(self) -> tuple[float, float]:
        """Where a fixed node stands (references always have a place: validate())."""
        if self.x_m is None or self.y_m is None:
            raise ScenarioError(f"node {self.node_id} ({self.role}) has no position")
        return self.x_m, self.y_m


@dataclass(frozen=True)
class Obstacle:
    """Furniture that attenuates any link passing through it."""

    rect: Rect
    loss_db: float


@dataclass(frozen=True)
class DaySpec:
    """One furniture layout: the seed of its fields and the obstacles in the room."""

    seed: int
    obstacles: tuple[Obstacle, ...] = ()
    # Where a red object sits that the authors' tracker sometimes locked onto.
    distractor_xy_m: tuple[float, float] = (2.0, -1.9)


@dataclass(frozen=True)
class RadioParams:
    frequency_ghz: float = 2.437  # channel 6
    rssi_at_1m_dbm: float = -50.0  # includes TX power and antenna gains
    path_loss_exponent: float = 2.03
    shadowing_sigma_db: float = 0.8
    shadowing_decorrelation_m: float = 0.4
    shadowing_grid_m: float = 0.2
    rician_k_db: float = 12.0
    fading_paths: int = 24
    body_block_db: float = 4.0
    # The target's board (its PCB antenna, the robot's body around it) is not isotropic:
    # its gain towards the WAP changes with the robot's heading (std over all headings,
    # dB). 3.6 dB: issue 22 measured a heading term of 3.0-3.7 dB std on the authors'
    # moving sessions (the harmonics fitted beside 10 log10 d), about 9-16 dB peak to peak.
    target_antenna_ripple_db: float = 3.6
    # Share of that ripple's power in the second harmonic: none, because on lanes driven
    # up and down the second harmonic is the same both ways, a function of place, and the
    # authors' smooth x, y field explains little (issue 22: R² +0.06 to +0.19 over
    # distance alone, against +0.08 to +0.50 for the heading).
    target_antenna_second_share: float = 0.0
    # How far the pattern turns with the line-of-sight bearing to the WAP as the robot
    # moves (1: fully, 0: a pattern in the robot's frame only). Fully, removing a term in
    # the heading alone left the simulated RSSI up to 14 s off the camera; the authors'
    # sessions show 0-10 s (issue 22), as a pattern that follows a quarter of it does.
    target_antenna_bearing_weight: float = 0.25
    # ... and the board is mounted on the robot anew each session, at any angle: the
    # pattern turns with the mount. The heading term's first harmonic then makes the
    # target's RSSI lead the camera distance in some sessions and lag it in others, as
    # the authors' 0.12 s sessions do (36 s ahead, 66 s and 18 s behind on the raw logs'
    # times, issue 22; docs/simulator.md).
    target_mount_per_session: bool = True
    chip_offset_sigma_db: float = 2.0
    day_offset_sigma_db: float = 3.0
    # Every node's level moves together from one session to the next (the WAP's transmit
    # power and antenna): the authors' pos1 session reads 12 dB below 31-05_2/3 on all five.
    session_offset_sigma_db: float = 6.0
    # ... and each node's own level moves a little too (boards re-mounted, antennas turned):
    # the real target reads +2.1, +5.0 and +2.9 dB above the references' mean.
    node_session_offset_sigma_db: float = 1.5
    drift_slow_sigma_db: float = 0.6
    drift_slow_tau_s: float = 60.0
    drift_fast_sigma_db: float = 0.35
    drift_fast_tau_s: float = 2.0
    # The target's link alone varies over seconds more than the fixed links (people and
    # the robot's own body around it): the real residual about the path-loss fit loses
    # half its correlation within about 5 s (docs/simulator.md, "The target link").
    target_drift_sigma_db: float = 2.0
    target_drift_tau_s: float = 3.0
    # Per-beacon measurement noise: readings chatter between neighbouring integers
    # now and then (the references' 1-3 % of changing rows at 0.12 s).
    target_measurement_sigma_db: float = 0.03
    reference_measurement_sigma_db: float = 0.018
    # Disturbed episodes on the target's link (people moving near the robot, its
    # motors): for a while every beacon reads with extra noise of this sigma. The
    # real reference nodes show no such episodes, so they get none.
    target_disturbance_rate_hz: float = 0.005  # episodes starting per second
    target_disturbance_mean_s: float = 4.0
    disturbance_sigma_db: float = 2.0
    beacon_interval_s: float = 0.1024  # 100 TU, the 802.11 default
    beacon_miss_prob: float = 0.01
    failure_prob: float = 0.0005  # per beacon: WiFi.RSSI() returns 31
    sample_period_s: float = NODE_SAMPLE_PERIOD_S
    latency_s: float = 0.004  # node sample -> CCU receive (ESP-NOW + serial + USB)
    latency_jitter_s: float = 0.0015
    reading_loss_prob: float = 0.002


@dataclass(frozen=True)
class MotionParams:
    pattern: str = "lawnmower"  # or "random"
    region: Rect = field(default_factory=lambda: Rect(-1.6, 2.0, -1.25, 0.55))
    lane_axis: str = "y"  # passes run along this axis
    lane_spacing_m: float = 0.9
    start_lane: int = 0  # lane the sweep starts on; -1 = drawn from the session seed
    # The authors' pace on their rows' true times (issue 22: the sorted files' rows are
    # 0.22 s apart on average, not the 0.12 s their T column suggested): the earlier
    # 0.1 m/s, 1.8 +- 0.5 s pauses stretched by 0.22 / 0.12.
    speed_mps: float = 0.055  # while moving
    step_m: float = 0.06  # stop-and-go: distance per move (0 = drive continuously)
    dwell_s: float = 3.25  # stop-and-go: pause between moves
    dwell_jitter_s: float = 0.9
    random_waypoints: int = 40  # "random": waypoints per loop of the smooth path


@dataclass(frozen=True)
class CameraParams:
    fps: float = 20.0
    noise_m: float = 0.0007
    glitch_burst_rate_hz: float = 0.05  # bursts of frames locked onto a distractor
    glitch_burst_frames: float = 6.0  # mean length of a burst
    glitch_fraction_in_burst: float = 0.5
    gap_rate_hz: float = 0.01  # runs of frames without a trusted detection
    gap_frames: float = 8.0
    # The robot's ArUco marker: its id, and the heading's noise (degrees, as
    # `python -m host.bench camera` measures the detector on rendered frames).
    marker_id: int = 7
    heading_noise_deg: float = 0.7


@dataclass(frozen=True)
class Scenario:
    name: str
    room: Rect
    arena: Rect
    wap: tuple[float, float]
    nodes: tuple[NodeSpec, ...]
    days: tuple[DaySpec, ...]
    robot_radius_m: float = 0.17
    hardware_seed: int = 2019
    radio: RadioParams = field(default_factory=RadioParams)
    motion: MotionParams = field(default_factory=MotionParams)
    camera: CameraParams = field(default_factory=CameraParams)

    @property
    def references(self) -> tuple[NodeSpec, ...]:
        return tuple(n for n in self.nodes if n.role == ROLE_REFERENCE)

    @property
    def targets(self) -> tuple[NodeSpec, ...]:
        return tuple(n for n in self.nodes if n.role == ROLE_TARGET)

    def with_extra_targets(self, count: int) -> Scenario:
        """This world with `count` more targets (ids 5, 6, ...), each on its own robot."""
        if count < 0:
            raise ScenarioError(f"number of extra targets must be >= 0, got {count}")
        used = {n.node_id for n in self.nodes}
        extra: list[NodeSpec] = []
        next_id = FIRST_EXTRA_TARGET_ID
        while len(extra) < count:
            if next_id not in used:
                extra.append(NodeSpec(next_id, ROLE_TARGET))
            next_id += 1
        return replace(self, nodes=self.nodes + tuple(extra))


T = TypeVar("T")


def _build(cls: type[T], raw: Any, where: str) -> T:
    """A dataclass from a JSON object, rejecting unknown keys and wrong types."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected an object, got {type(raw).__name__}")
    hints = get_type_hints(cls)
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {', '.join(unknown)}")
    values = {}
    for name, value in raw.items():
        values[name] = _convert(hints[name], value, f"{where}.{name}")
    try:
        return cls(**values)
    except TypeError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _convert(hint: Any, value: Any, where: str) -> Any:
    text = str(hint)
    if isinstance(hint, type) and is_dataclass(hint):
        return _build(hint, value, where)
    if hint is float or text == "float | None":
        if value is None and "None" in text:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    if text.startswith("tuple[float, float]"):
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(v, (int, float)) for v in value)):
            raise ScenarioError(f"{where}: expected [x, y], got {value!r}")
        return (float(value[0]), float(value[1]))
    if text.startswith("tuple["):
        if not isinstance(value, list):
            raise ScenarioError(f"{where}: expected a list, got {value!r}")
        item = hint.__args__[0]
        return tuple(_convert(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    raise ScenarioError(f"{where}: unsupported field type {text}")  # pragma: no cover


def _check(s: Scenario) -> None:
    if not s.room.contains(s.arena):
        raise ScenarioError("arena must lie inside the room")
    if not s.arena.contains(s.motion.region):
        raise ScenarioError("motion.region must lie inside the arena")
    ids = [n.node_id for n in s.nodes]
    if len(set(ids)) != len(ids):
        raise ScenarioError(f"node ids must be unique, got {ids}")
    for n in s.nodes:
        if n.role not in ROLES:
            raise ScenarioError(f"node {n.node_id}: role must be target or reference")
        if n.role == ROLE_REFERENCE and (n.x_m is None or n.y_m is None):
            raise ScenarioError(f"reference node {n.node_id} needs x_m and y_m")
    if not s.targets:
        raise ScenarioError("a scenario needs at least one target node")
    if not s.days:
        raise ScenarioError("a scenario needs at least one day")
    if s.motion.pattern not in ("lawnmower", "random"):
        raise ScenarioError(f"motion.pattern must be lawnmower or random, "
                            f"got {s.motion.pattern!r}")
    if s.motion.lane_axis not in ("x", "y"):
        raise ScenarioError("motion.lane_axis must be x or y")
    if not 0.0 < s.motion.speed_mps <= 1.0:
        raise ScenarioError("motion.speed_mps must be in (0, 1] m/s")
    r = s.radio
    if r.beacon_interval_s <= 0 or r.sample_period_s <= 0 or r.fading_paths < 1:
        raise ScenarioError("radio: beacon_interval_s, sample_period_s > 0 and "
                            "fading_paths >= 1 required")
    for name in ("target_antenna_second_share", "target_antenna_bearing_weight"):
        if not 0.0 <= getattr(r, name) <= 1.0:
            raise ScenarioError(f"radio.{name} must be in [0, 1]")
    if s.camera.heading_noise_deg < 0:
        raise ScenarioError("camera.heading_noise_deg must be >= 0")
    for name in ("beacon_miss_prob", "failure_prob", "reading_loss_prob"):
        if not 0.0 <= getattr(r, name) < 1.0:
            raise ScenarioError(f"radio.{name} must be in [0, 1)")


def scenario_from_dict(raw: Any) -> Scenario:
    scenario = _build(Scenario, raw, "scenario")
    _check(scenario)
    return scenario


def load_scenario(path: Path | str | None = None) -> Scenario:
    """A scenario file, or the packaged default (the paper's layout) when path is None."""
    if path is None:
        text = resources.files("host.sim").joinpath("scenarios/default.json").read_text()
        where = "default.json"
    else:
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read scenario ({exc.strerror})") from None
        where = str(path)
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{where}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    try:
        return scenario_from_dict(raw)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None

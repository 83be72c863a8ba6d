"""One simulated session: a world for a scenario and day, driven for a while.

Randomness comes from three independent seeds, so that what should stay fixed
does: the hardware seed (each chip's offset: the same boards every day), the
day's seed (the furniture: shadowing field, multipath, the day's offset) and
the session seed (the robot's schedule, temporal drift, beacon phases,
measurement noise, failures, camera noise and glitches). The same three seeds
always give the same arrays.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from host.core.camera_file import CameraSample
from host.core.defaults import TICK_S
from host.core.session import ROLE_REFERENCE as SESSION_REFERENCE
from host.core.session import ROLE_TARGET as SESSION_TARGET
from host.core.session import NodeInfo, Point, SessionMeta, TickTable
from host.link.marker import MARKER_DICTIONARY, MARKER_SIDE_M
from host.link.ticks import interpolate_camera, latest_before
from host.sim.camera_render import pixel_to_metre_homography
from host.sim.camera_track import CameraTrack, camera_track
from host.sim.motion import Trajectory, make_trajectory
from host.sim.radio import (
    RSSI_FAILURE,
    BeaconTrace,
    FadingField,
    beacon_times,
    body_block_loss,
    chip_readout,
    disturbed,
    draw_antenna,
    draw_fading,
    link_power_dbm,
    smooth_process,
    wavelength_m,
)
from host.sim.scenario import ROLE_REFERENCE, DaySpec, MotionParams, Scenario, ScenarioError
from host.sim.shadowing import ShadowingField, gudmundson_field, obstacle_loss

MAIN_TARGET_ID = 0


def rng_for(*keys: int | str) -> np.random.Generator:
    """An independent generator per purpose; strings hash stably (crc32), not with hash()."""
    ints = [k if isinstance(k, int) else zlib.crc32(k.encode()) for k in keys]
    return np.random.default_rng(np.random.SeedSequence(ints))


@dataclass(frozen=True)
class World:
    """Everything fixed for one scenario on one day."""

    scenario: Scenario
    day_index: int
    day: DaySpec
    shadowing: ShadowingField
    fading: dict[int, FadingField]  # per node id
    offset_db: dict[int, float]  # chip offset + the day's offset, per node id


def build_world(scenario: Scenario, day_index: int) -> World:
    if not 0 <= day_index < len(scenario.days):
        raise ScenarioError(f"day {day_index} does not exist "
                            f"(scenario has days 0..{len(scenario.days) - 1})")
    day = scenario.days[day_index]
    r = scenario.radio
    shadowing = gudmundson_field(scenario.room, r.shadowing_sigma_db,
                                 r.shadowing_decorrelation_m, r.shadowing_grid_m,
                                 rng_for(day.seed, "shadowing"))
    day_offset = float(rng_for(day.seed, "day-offset").normal(0.0, r.day_offset_sigma_db))
    fading, offset = {}, {}
    for node in scenario.nodes:
        fading[node.node_id] = draw_fading(r, rng_for(day.seed, "fading", node.node_id))
        chip = (node.offset_db if node.offset_db is not None else
                rng_for(scenario.hardware_seed, "chip", node.node_id).normal(
                    0.0, r.chip_offset_sigma_db))
        offset[node.node_id] = float(chip) + day_offset
    return World(scenario, day_index, day, shadowing, fading, offset)


@dataclass(frozen=True)
class SimResult:
    meta: SessionMeta
    ticks: TickTable
    camera: CameraTrack
    traces: dict[int, BeaconTrace]  # per node id
    truth_t: np.ndarray  # tick times
    truth_xy: dict[int, np.ndarray]  # per target id: (T, 2) exact positions at truth_t
    # per target id: (T,) the robot's heading (°) at truth_t, as its trajectory drives it
    truth_heading_deg: dict[int, np.ndarray] = field(default_factory=dict)
    # per target id: (T,) the heading term in its received power (dB) at truth_t: what a
    # perfect antenna pattern would remove (target_antenna_db)
    truth_antenna_db: dict[int, np.ndarray] = field(default_factory=dict)


def _link_power(world: World, node_id: int, t: np.ndarray, trajectories: dict[int, Trajectory],
                seed: int) -> np.ndarray:
    """Continuous received power (dBm) of one node's link at times t."""
    s = world.scenario
    r = s.radio
    node = next(n for n in s.nodes if n.node_id == node_id)
    # The same draw for every node of the session: the WAP's level that session.
    drift = float(rng_for(seed, "session-offset").normal(0.0, r.session_offset_sigma_db))
    drift += float(rng_for(seed, "node-session-offset", node_id).normal(
        0.0, r.node_session_offset_sigma_db))
    drift += (smooth_process(t, r.drift_slow_sigma_db, r.drift_slow_tau_s,
                            rng_for(seed, "drift-slow", node_id))
             + smooth_process(t, r.drift_fast_sigma_db, r.drift_fast_tau_s,
                              rng_for(seed, "drift-fast", node_id)))
    if node.role == ROLE_REFERENCE:
        xy = np.array([[node.x_m, node.y_m]])
        static = link_power_dbm(xy, s.wap, r, world.offset_db[node_id], world.shadowing,
                                world.fading[node_id])[0]
        static -= obstacle_loss(xy, s.wap, world.day.obstacles)[0]
        robots = np.stack([traj.position(t) for traj in trajectories.values()])
        block = body_block_loss(node.position, s.wap, robots, s.robot_radius_m,
                                r.body_block_db, wavelength_m(r.frequency_ghz))
        return static - block + drift
    drift += smooth_process(t, r.target_drift_sigma_db, r.target_drift_tau_s,
                            rng_for(seed, "drift-target", node_id))
    trajectory = trajectories[node_id]
    xy = trajectory.position(t)
    power = link_power_dbm(xy, s.wap, r, world.offset_db[node_id], world.shadowing,
                           world.fading[node_id])
    power += target_antenna_db(s, node_id, seed, trajectory.heading_deg(t), xy)
    return power - obstacle_loss(xy, s.wap, world.day.obstacles) + drift


def target_antenna_db(s: Scenario, node_id: int, seed: int, heading_deg: np.ndarray,
                      xy: np.ndarray) -> np.ndarray:
    """The heading term in a target's received power (dB): its board's pattern (hardware
    seed), turned by the session's mount (session seed), towards the arrival direction
    at positions xy, for the robot's heading there."""
    r = s.radio
    antenna = draw_antenna(r.target_antenna_ripple_db, r.target_antenna_second_share,
                           rng_for(s.hardware_seed, "antenna", node_id))
    mount = (float(rng_for(seed, "antenna-mount", node_id).uniform(0.0, 2.0 * np.pi))
             if r.target_mount_per_session else 0.0)
    arrival = arrival_direction(s, xy, r.target_antenna_bearing_weight)
    return antenna.gain_db(np.radians(heading_deg) - arrival - mount)


def arrival_direction(s: Scenario, xy: np.ndarray, weight: float) -> np.ndarray:
    """The direction (rad) the target's antenna gain is taken towards, at positions xy:
    the line-of-sight bearing to the WAP turned towards the bearing from the middle of the
    robot's region by 1 - weight (weight 1: the bearing itself). Indoors the power comes
    over the direct path and reflections together, so the pattern follows the direct
    bearing only in part (docs/simulator.md, "Antenna pattern")."""
    bearing = np.arctan2(s.wap[1] - xy[:, 1], s.wap[0] - xy[:, 0])
    region = s.motion.region
    centre = np.arctan2(s.wap[1] - 0.5 * (region.y_min + region.y_max),
                        s.wap[0] - 0.5 * (region.x_min + region.x_max))
    return centre + weight * np.angle(np.exp(1j * (bearing - centre)))


def _sampled_readings(trace: BeaconTrace, duration_s: float, scenario: Scenario,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The node's 20 Hz sampler: (arrival time at the CCU, value) of each valid reading.

    Failed reads (31) are flagged by the firmware and carry no measurement,
    so they never become a tick value: the previous value stays and ages.
    """
    r = scenario.radio
    phase = rng.uniform(0.0, r.sample_period_s)
    sample_t = phase + np.arange(int(np.floor((duration_s - phase) / r.sample_period_s)) + 1) \
        * r.sample_period_s
    idx = np.searchsorted(trace.t_s, sample_t, side="right") - 1
    latency = np.maximum(r.latency_s + rng.normal(0.0, r.latency_jitter_s, len(sample_t)), 5e-4)
    arrival = np.maximum.accumulate(sample_t + latency)
    delivered = rng.random(len(sample_t)) >= r.reading_loss_prob
    keep = (idx >= 0) & delivered
    values = trace.rssi[np.maximum(idx, 0)]
    keep &= values != RSSI_FAILURE
    return arrival[keep], values[keep].astype(np.float32)


def _session_meta(world: World, seed: int, minutes: float, scenario_label: str,
                  name: str) -> SessionMeta:
    s = world.scenario
    nodes = []
    for n in s.nodes:
        mac = f"5c:cf:7f:00:00:{n.node_id:02x}"
        if n.role == ROLE_REFERENCE:
            nodes.append(NodeInfo(n.node_id, SESSION_REFERENCE, n.x_m, n.y_m, mac))
        else:
            nodes.append(NodeInfo(n.node_id, SESSION_TARGET, None, None, mac))
    homography = pixel_to_metre_homography()
    return SessionMeta(
        name=name, source="sim", tick_s=TICK_S, wap=Point(*s.wap), nodes=nodes, host="sim",
        camera={"source": "sim", "fps": s.camera.fps,
                "homography_pixel_to_metre": [[round(v, 12) for v in row]
                                              for row in homography.tolist()],
                "marker": {"dictionary": MARKER_DICTIONARY, "side_m": MARKER_SIDE_M,
                           "followed": s.camera.marker_id,
                           "by_node": {str(MAIN_TARGET_ID): s.camera.marker_id}}},
        firmware={"source": "sim"},
        extra={"scenario": s.name, "scenario_file": scenario_label, "day": world.day_index,
               "seed": seed, "minutes": minutes, "truth_target": MAIN_TARGET_ID,
               "rssi_failure_value": RSSI_FAILURE,
               "failed_reads": "in traces.csv as 31; never a tick value (the previous "
                               "value is held and its age grows)"},
    )


def _motion_for(motion: MotionParams, k: int) -> MotionParams:
    """The k-th robot starts two lanes further on, so several robots do not drive in step."""
    if k == 0 or motion.start_lane < 0:
        return motion
    return replace(motion, start_lane=motion.start_lane + 2 * k)


def simulate(scenario: Scenario, day_index: int = 0, minutes: float = 30.0, seed: int = 0,
             scenario_label: str = "default", name: str = "sim") -> SimResult:
    if minutes <= 0:
        raise ScenarioError(f"minutes must be > 0, got {minutes}")
    world = build_world(scenario, day_index)
    duration = minutes * 60.0
    trajectories = {n.node_id: make_trajectory(_motion_for(scenario.motion, k), duration,
                                               rng_for(seed, "motion", n.node_id))
                    for k, n in enumerate(scenario.targets)}
    ticks_t = np.arange(int(round(duration / TICK_S))) * TICK_S
    node_ids = tuple(n.node_id for n in scenario.nodes)
    rssi = np.empty((len(ticks_t), len(node_ids)), dtype=np.float32)
    age = np.empty_like(rssi)
    traces = {}
    reference_columns = {j for j, n in enumerate(scenario.nodes) if n.role == ROLE_REFERENCE}
    for j, node_id in enumerate(node_ids):
        bt = beacon_times(duration, scenario.radio, rng_for(seed, "beacons", node_id))
        power = _link_power(world, node_id, bt, trajectories, seed)
        r = scenario.radio
        is_ref = j in reference_columns
        sigma = r.reference_measurement_sigma_db if is_ref else r.target_measurement_sigma_db
        rate = 0.0 if is_ref else r.target_disturbance_rate_hz
        noisy = disturbed(bt, rate, r.target_disturbance_mean_s,
                          rng_for(seed, "disturbance", node_id))
        traces[node_id] = chip_readout(bt, power, sigma, noisy, r.disturbance_sigma_db,
                                       r.failure_prob, rng_for(seed, "chip-readout", node_id))
        arrival, values = _sampled_readings(traces[node_id], duration, scenario,
                                            rng_for(seed, "sampler", node_id))
        rssi[:, j], age[:, j] = latest_before(arrival, values, ticks_t)
    main = MAIN_TARGET_ID if MAIN_TARGET_ID in trajectories else min(trajectories)
    track = camera_track(trajectories[main], duration, scenario.camera,
                         world.day.distractor_xy_m, rng_for(seed, "camera"))
    cx, cy = interpolate_camera(camera_samples(track), ticks_t)
    table = TickTable(t_s=ticks_t, node_ids=node_ids, rssi_dbm=rssi, age_s=age,
                      distance_m=np.hypot(cx - scenario.wap[0], cy - scenario.wap[1]),
                      x_m=cx, y_m=cy)
    meta = _session_meta(world, seed, minutes, scenario_label, name)
    meta.extra["truth_target"] = main
    truth = {tid: traj.position(ticks_t) for tid, traj in trajectories.items()}
    heading = {tid: traj.heading_deg(ticks_t) for tid, traj in trajectories.items()}
    antenna = {tid: target_antenna_db(scenario, tid, seed, heading[tid], truth[tid])
               for tid in trajectories}
    return SimResult(meta, table, track, traces, ticks_t, truth, heading, antenna)


def camera_samples(track: CameraTrack) -> list[CameraSample]:
    """camera.csv's rows of a simulated track (with the marker's heading, where it has one)."""
    headings = (track.heading_deg if track.heading_deg is not None
                else np.full(len(track.t_s), np.nan))
    samples = []
    for t, x, y, q, h in zip(track.t_s, track.x_m, track.y_m, track.quality, headings,
                             strict=True):
        seen = bool(np.isfinite(h))
        samples.append(CameraSample(float(t), float(x), float(y), float(q), float(h),
                                    track.marker_id if seen else None,
                                    "marker" if seen else "none"))
    return samples

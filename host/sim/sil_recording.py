"""A replayable recording made without hardware: simulator session -> firmware SIL -> raw.bin.

The simulator (host.sim.generate, in this process) writes the world's per-node RSSI
traces and the camera track as a session; the firmware's software-in-the-loop build
(`make sil`, found by host.sim.sil_binary) runs the real node and coordinator
sources on those traces and writes the coordinator's serial bytes as raw.bin. The
result is a session directory like any recorded one, which is how the bundled demo
recording is made (`make demo-data`) and what `python -m host.infer --sim` plays back.

The demo is the product's real use: a lab trains on recordings of its own room and
then runs live in it. So it is a new session (seed 11; the shipped model's training
sessions use other seeds, models/recipes/shipped.json) in a furniture layout the model
was trained on (day 0):

    python -m host.sim.sil_recording --out host/data/demo --day 0 --minutes 1.5 --seed 11

With `--gyro` the target nodes run the WITH_GYRO firmware on a simulated MPU-6050
(`rssi_sil --gyro`: a 1 deg/s bias, its wander, white noise) whose true heading is
the robot's direction of travel (gyro_truth.csv in the session), turning at
GYRO_TURN_RATE_DPS where the simulated path has a corner; raw.bin then carries each
reading's HEADING frame.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

from host.core.cli import make_parser, run_tool
from host.core.session import RAW_FILE
from host.sim.generate import SimResult, simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import TRACES_FILE, write_sim_session
from host.sim.sil_binary import SimulationError, sil_binary

__all__ = ["DEMO_RECORDING", "SimulationError", "simulate_recording", "simulate_session"]

# The bundled demo recording (`make demo-data`), what host.infer plays with no source.
DEMO_RECORDING = Path(__file__).resolve().parent.parent / "data" / "demo"
DEMO_DAY, DEMO_MINUTES, DEMO_SEED = 0, 1.5, 11
SIL_SUMMARY_FILE = "sil_summary.json"
GYRO_TRUTH_FILE = "gyro_truth.csv"  # the gyro's true heading (rssi_sil --gyro's input)
# The simulated path turns on the spot at its corners; a real robot turns in finite
# time, and a gyro read at 200 Hz clips at 250 deg/s.
GYRO_TURN_RATE_DPS = 90.0


def simulate_session(out: Path, day: int, minutes: float, seed: int, extra_targets: int = 0,
                     scenario: Path | None = None) -> SimResult:
    """What `python -m host.sim session` writes (same bytes for the same arguments):
    session.json, ticks.csv, camera.csv, traces.csv, truth*.csv; existing files in
    `out` are overwritten."""
    world = load_scenario(scenario).with_extra_targets(extra_targets)
    result = simulate(world, day, minutes, seed, scenario_label=str(scenario or "default"),
                      name=out.name)
    write_sim_session(result, out)
    return result


def travel_heading_deg(t_s: np.ndarray, xy: np.ndarray,
                       turn_rate_dps: float = GYRO_TURN_RATE_DPS) -> np.ndarray:
    """Continuous heading (degrees, never wrapped) of a robot along positions `xy` at
    times `t_s`: its direction of travel, held while it stands, each corner taken the
    short way round at `turn_rate_dps`."""
    step = np.diff(xy, axis=0)
    moving = np.hypot(step[:, 0], step[:, 1]) > 1e-6
    direction = np.degrees(np.arctan2(step[:, 1], step[:, 0]))
    if not moving.any():
        return np.zeros(len(t_s))
    wanted = np.empty(len(t_s))
    last = direction[np.flatnonzero(moving)[0]]
    for k in range(len(t_s)):
        if k < len(step) and moving[k]:
            last = direction[k]
        wanted[k] = last
    heading = np.empty(len(t_s))
    heading[0] = wanted[0]
    for k in range(1, len(t_s)):
        turn = (wanted[k] - heading[k - 1] + 180.0) % 360.0 - 180.0
        limit = turn_rate_dps * (t_s[k] - t_s[k - 1])
        heading[k] = heading[k - 1] + float(np.clip(turn, -limit, limit))
    return heading


def write_gyro_truth(result: SimResult, path: Path) -> Path:
    """Every target's travel heading at the session's truth times (rssi_sil --gyro)."""
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t_s", "node_id", "heading_deg"])
        for target, xy in sorted(result.truth_xy.items()):
            for t, h in zip(result.truth_t, travel_heading_deg(result.truth_t, xy), strict=True):
                w.writerow([f"{t:.4f}", target, f"{h:.4f}"])
    return path


def run_sil(traces: Path, raw: Path, seed: int, summary: Path | None = None,
            sil: Path | None = None, gyro_truth: Path | None = None) -> None:
    """The firmware SIL on a traces.csv, writing the coordinator's serial bytes to `raw`;
    with `gyro_truth`, the targets listed there carry a simulated gyro."""
    cmd = [str(sil_binary(sil)), "--trace", str(traces), "--out", str(raw), "--seed", str(seed)]
    if summary is not None:
        cmd += ["--summary-json", str(summary)]
    if gyro_truth is not None:
        cmd += ["--gyro", str(gyro_truth)]
    raw.unlink(missing_ok=True)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SimulationError(f"rssi_sil failed (exit {proc.returncode}): {tail}")


def simulate_recording(out: Path, day: int, minutes: float, seed: int, targets: int = 1,
                       sil: Path | None = None, gyro: bool = False) -> Path:
    """Write a session with raw.bin into `out` (its files replaced); returns `out`.
    `gyro`: the targets carry a simulated MPU-6050 (gyro_truth.csv is its truth)."""
    if targets < 1:
        raise SimulationError(f"need at least one target, got {targets}")
    binary = sil_binary(sil)  # before minutes of simulation, not after
    result = simulate_session(out, day, minutes, seed, extra_targets=targets - 1)
    truth = write_gyro_truth(result, out / GYRO_TRUTH_FILE) if gyro else None
    run_sil(out / TRACES_FILE, out / RAW_FILE, seed, out / SIL_SUMMARY_FILE, binary, truth)
    return out


TOOL = "host.sim.sil_recording"


def main(argv: list[str] | None = None) -> int:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--out", type=Path, required=True, help="session directory to (re)write")
    p.add_argument("--day", type=int, default=DEMO_DAY,
                   help="simulated furniture layout 0-15 (the demo's is trained on; days 3 "
                        "and 12-15 are not)")
    p.add_argument("--minutes", type=float, default=DEMO_MINUTES)
    p.add_argument("--seed", type=int, default=DEMO_SEED,
                   help="session seed: robot path, drift, noise")
    p.add_argument("--targets", type=int, default=1, help="target nodes in total")
    p.add_argument("--sil", type=Path, default=None,
                   help="rssi_sil binary (default: $WIFI_DISTANCE_SIL, else the repository's "
                        "firmware/build/sil/rssi_sil)")
    p.add_argument("--gyro", action="store_true",
                   help="targets carry a simulated MPU-6050 (the WITH_GYRO firmware): raw.bin "
                        "gets their heading")
    args = p.parse_args(argv)
    return run_tool(TOOL, lambda: _record(args))


def _record(args: argparse.Namespace) -> int:
    out = simulate_recording(args.out, args.day, args.minutes, args.seed, args.targets,
                             args.sil, gyro=args.gyro)
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"wrote {out}: day {args.day}, {args.minutes:g} min, seed {args.seed}, "
          f"{args.targets} target(s), {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

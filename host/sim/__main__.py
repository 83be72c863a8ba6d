"""`python -m host.sim {session,frames,stats,crb,report}`: the simulator's command line."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from host.core.cli import add_commands, make_parser, run_tool
from host.core.session import META_FILE, SessionError, find_sessions, load_session
from host.sim.crb import reference_sigma, scenario_bounds, target_sigma
from host.sim.frames import render_sequence
from host.sim.generate import simulate
from host.sim.scenario import load_scenario
from host.sim.session_files import write_sim_session
from host.sim.sil_recording import simulate_recording
from host.sim.stats import check_against, format_stats, session_stats

DEFAULT_MINUTES = 30.0


def _scenario(args: argparse.Namespace):
    scenario = load_scenario(args.scenario)
    return scenario.with_extra_targets(getattr(args, "targets", 0))


def cmd_session(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if (out / META_FILE).exists() and not args.force:
        raise SessionError(f"{out} already holds a session (use --force to overwrite it)")
    if args.gyro and not args.sil:
        raise SessionError("--gyro needs --sil (the gyro is simulated in the firmware's SIL)")
    if args.sil:
        return _session_through_sil(args, out)
    scenario = _scenario(args)
    result = simulate(scenario, args.day, args.minutes, args.seed,
                      scenario_label=str(args.scenario or "default"), name=out.name)
    write_sim_session(result, out)
    print(f"wrote {out}: {len(result.ticks)} ticks, {len(result.camera.t_s)} camera frames, "
          f"{sum(len(t.t_s) for t in result.traces.values())} trace rows "
          f"(scenario {scenario.name}, day {args.day}, seed {args.seed})")
    return 0


def _session_through_sil(args: argparse.Namespace, out: Path) -> int:
    """The simulated session plus raw.bin: the coordinator's serial stream from the
    firmware's SIL build run on the session's traces (host.sim.sil_recording)."""
    if args.scenario is not None:
        raise SessionError("--sil runs the default scenario only (drop --scenario, or run "
                           "firmware/build/sil/rssi_sil on the session's traces.csv)")
    simulate_recording(out, day=args.day, minutes=args.minutes, seed=args.seed,
                       targets=args.targets + 1, gyro=args.gyro)
    meta = load_session(out).meta
    print(f"wrote {out}: a simulated session with raw.bin from the firmware SIL "
          f"(day {args.day}, seed {args.seed}, {args.minutes:g} min, "
          f"{_count(len(meta.target_ids), 'target')}); train on it with `python -m host.train "
          f"--data {out}`, replay it with `python -m host.infer --replay {out}`")
    return 0


def cmd_frames(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    csv_path = render_sequence(scenario, Path(args.out), args.count, args.seed,
                               speed_mps=args.speed, distractors=not args.no_distractors,
                               lighting_change=not args.no_lighting_change,
                               marker_id=args.marker)
    print(f"wrote {args.count} frames to {args.out}; truth in {csv_path}")
    return 0


def _session_paths(paths: list[str]) -> list[Path]:
    found: list[Path] = []
    for p in paths:
        found += find_sessions(p)
    return found


def cmd_stats(args: argparse.Namespace) -> int:
    sessions = [load_session(p) for p in _session_paths(args.sessions)]
    stats = [session_stats(s, args.interval) for s in sessions]
    real = ([session_stats(load_session(p)) for p in _session_paths(args.against)]
            if args.against else [])
    checks = {s.name: check_against(s, real) for s in sessions} if real else {}
    if args.json:
        doc: dict[str, Any] = {"sessions": [s.to_dict() for s in stats]}
        if checks:
            doc["checks"] = {name: [{**asdict(c), "ok": c.ok} for c in cs]
                             for name, cs in checks.items()}
        print(json.dumps(doc, indent=2, sort_keys=True))
    else:
        for s in stats:
            print(format_stats(s))
        for name, cs in checks.items():
            bad = [c for c in cs if not c.ok]
            print(f"{name}: {len(cs) - len(bad)}/{len(cs)} statistics inside the real bands")
            for c in bad:
                print(f"  outside: node {c.node_id} {c.stat} at {c.interval_s:.3f} s = "
                      f"{c.value:.3f}, band [{c.low:.3f}, {c.high:.3f}]")
    return 0 if all(c.ok for cs in checks.values() for c in cs) else 1


def _count(n: int, noun: str) -> str:
    """`1 target`, `3 targets`."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def cmd_crb(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    r = scenario.radio
    print(f"scenario {scenario.name}: path-loss exponent n = {r.path_loss_exponent}, "
          f"{args.samples} independent reading(s) per estimate")
    for label, budget in (("target", target_sigma(r)), ("reference", reference_sigma(r))):
        parts = ", ".join(f"{k} {v ** 0.5:.2f}" for k, v in asdict(budget).items())
        print(f"  sigma({label}) = {budget.total_db:.2f} dB  ({parts})")
    print(f"  {'node':>4} {'role':<9} {'d_m':>6} {'sigma_db':>8} {'crb_m':>7} {'crb_rel':>7}")
    for b in scenario_bounds(scenario, args.distances, args.samples):
        print(f"  {b.node_id:>4} {b.role:<9} {b.distance_m:>6.2f} {b.sigma_db:>8.2f} "
              f"{b.crb_m:>7.3f} {b.crb_m / b.distance_m:>7.1%}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    # matplotlib is only needed here: import it only when asked.
    from host.sim.calibration_report import build_report

    print(build_report(Path(args.real), Path(args.img_dir), args.minutes, args.seeds,
                       progress=not args.quiet))
    return 0


TOOL = "host.sim"


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, "Calibrated simulator of the RSSI testbed (docs/simulator.md).")
    sub = add_commands(p, dest="command", required=True)

    s = sub.add_parser("session", help="write a simulated session directory",
                       description="Simulate a session: session.json, ticks.csv (50 ms), "
                                   "camera.csv, traces.csv (for the firmware SIL), truth.csv.")
    s.add_argument("--out", required=True, help="session directory to create")
    s.add_argument("--scenario", help="scenario JSON (default: the paper's layout)")
    s.add_argument("--day", type=int, default=0,
                   help="furniture layout / day index (0-15 in the default scenario: 0-3 are the "
                        "testbed's, 4-15 extra layouts)")
    s.add_argument("--minutes", type=float, default=DEFAULT_MINUTES,
                   help="session length")
    s.add_argument("--seed", type=int, default=0, help="session seed")
    s.add_argument("--targets", type=int, default=0,
                   help="extra targets (ids 5, 6, ...) on robots of their own")
    s.add_argument("--sil", action="store_true",
                   help="also write raw.bin: the coordinator's serial stream from the "
                        "firmware's SIL build (`make sil`) run on the traces, so the "
                        "session replays like a recording (host.infer --replay)")
    s.add_argument("--gyro", action="store_true",
                   help="with --sil: the targets carry a simulated MPU-6050 (the WITH_GYRO "
                        "firmware), so raw.bin holds their heading; gyro_truth.csv its truth")
    s.add_argument("--force", action="store_true", help="overwrite an existing session")
    s.set_defaults(func=cmd_session)

    f = sub.add_parser("frames", help="render ceiling-camera frames with true positions",
                       description="Render 1280x720 frames of the robot's red patch or ArUco "
                                   "marker (perspective, blur, noise, lighting change, red "
                                   "distractors).")
    f.add_argument("--out", required=True, help="a directory (PNGs) or a .mp4/.avi file")
    f.add_argument("--count", type=int, default=100, help="number of frames")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--speed", type=float, default=0.3, help="robot speed, m/s")
    f.add_argument("--scenario", help="scenario JSON (default: the paper's layout)")
    f.add_argument("--no-distractors", action="store_true", help="no red distractor objects")
    f.add_argument("--no-lighting-change", action="store_true",
                   help="keep the lighting constant")
    f.add_argument("--marker", type=int, choices=range(50), metavar="ID",
                   help="the robot carries ArUco marker ID (DICT_4X4_50, 0..49) instead of "
                        "the red patch")
    f.set_defaults(func=cmd_frames)

    st = sub.add_parser("stats", help="calibration statistics of sessions",
                        description="Per session, per node: RSSI std, fraction of rows whose "
                                    "value changes, correlation of distance with RSSI, lag-1 "
                                    "autocorrelation; for the target link: correlation of "
                                    "distance with -dBm, the path-loss exponent fitted against "
                                    "10 log10 d, the distance half-life and range. At each "
                                    "session's own row interval unless --interval. Where "
                                    "camera.csv has the robot's heading: R² of distance alone, "
                                    "with 3 heading harmonics, with a smooth x,y field, with "
                                    "both, the heading term's std and the RSSI's lag before and "
                                    "after removing it, on a 0.12 s grid (docs/simulator.md, "
                                    "Heading). Figures in seconds of a session with "
                                    "approximate times (the authors' sorted files) are "
                                    "labelled so.")
    st.add_argument("sessions", nargs="+", help="session directories (or folders of them)")
    st.add_argument("--interval", type=float,
                    help="resample to this row interval first (s), e.g. 0.12 or 1.0")
    st.add_argument("--against", nargs="+", metavar="REAL",
                    help="real sessions: resample each session to 0.12 s and check every "
                         "statistic against the real sessions' [min, max], each end moved out "
                         "by a quarter of its value (issue 12's bands for the target link's "
                         "correlation and exponent; the 0.12 s sessions only for the "
                         "interval-dependent ones); exit 1 if any is outside")
    st.add_argument("--json", action="store_true", help="machine-readable output")
    st.set_defaults(func=cmd_stats)

    c = sub.add_parser("crb", help="Cramér-Rao bound on range per link",
                       description="std(d) >= (ln10/10) (sigma/n) d for the scenario's links.")
    c.add_argument("--scenario", help="scenario JSON (default: the paper's layout)")
    c.add_argument("--distances", type=float, nargs="+", default=[0.5, 1.0, 2.0, 3.0],
                   help="target distances to evaluate (m)")
    c.add_argument("--samples", type=int, default=1,
                   help="independent readings per estimate")
    c.set_defaults(func=cmd_crb)

    r = sub.add_parser("report", help="calibration table and plots for docs/simulator.md",
                       description="Import the authors' sessions, simulate every default "
                                   "session (days x --seeds at --minutes), print each one's "
                                   "statistics against the real sessions' range in Markdown, "
                                   "saying which fall outside, and write the sim_*.png plots.")
    r.add_argument("--real", default="../shared/datasets/sankhe2019",
                   help="folder with the authors' *_sorted.csv files")
    r.add_argument("--img-dir", default="docs/img", help="where the PNGs go")
    r.add_argument("--minutes", type=float, default=DEFAULT_MINUTES,
                   help="length of each simulated session")
    r.add_argument("--seeds", type=int, default=5, help="session seeds 0..N-1 per day")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_report)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: int(args.func(args)))


if __name__ == "__main__":
    sys.exit(main())

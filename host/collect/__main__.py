"""`python -m host.collect [record] ...`: record sessions, inspect and rebuild them, calibrate
the camera, import the authors' data. `python -m host.collect --port X --out DIR` records."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from host.core.cli import add_commands, make_parser, parse_speed, run_tool
from host.core.limits import SESSION_MAX_S, bounded_float
from host.core.sankhe2019_raw import ROUTER_CM
from host.core.session import SessionError
from host.link.detect import DEFAULT_BAUD

COMMANDS = ("record", "spin", "fit-antenna", "dump", "rebuild", "calibrate", "marker",
            "import-sankhe2019")
EXIT_BAD_INPUT = 2
EXIT_WRITE_FAILED = 1  # docs/recording.md: raw.bin could not be written (a full disk)


TOOL = "host.collect"


def build_parser() -> argparse.ArgumentParser:
    parser = make_parser(
        TOOL,
        "Record the coordinator's serial stream and the camera ground truth into "
                    "session directories (docs/recording.md). With no command, `record`.",
        epilog="examples:\n"
               "  python -m host.collect --port /dev/ttyUSB0 --out sessions/run1\n"
               "  python -m host.collect --out sessions/run2 --camera 0 --calibration cal.json\n"
               "  python -m host.collect calibrate --camera 0 --points 102,80 1180,84 98,650 "
               "1176,640 --marker 0=7\n"
               "  python -m host.collect marker 7\n"
               "  python -m host.collect dump sessions/run1 --summary\n"
               "  python -m host.collect rebuild sessions/run1\n"
               "  python -m host.collect import-sankhe2019 ../shared/datasets/sankhe2019 "
               "--out sessions/authors")
    sub = add_commands(parser, dest="command", metavar="COMMAND")

    rec = sub.add_parser("record", help="record a session (the default command)",
                         description="Record raw serial bytes, the camera track and, at the "
                                     "end, the 20 Hz tick table. Ctrl-C or SIGTERM ends it "
                                     "cleanly.")
    spin = sub.add_parser("spin", help="record the robot turning in place and fit its "
                                       "antenna pattern (antenna.json)",
                          description="Record a session (as `record`) while the robot turns "
                                      "in place, two turns or more, then fit the target's "
                                      "heading pattern and write DIR/antenna.json for "
                                      "`host.infer --antenna` (docs/recording.md).")
    for p in (rec, spin):  # a spin is recorded as any session is
        _record_options(p)
    _antenna_options(spin, turns_default=2.0)

    fit = sub.add_parser("fit-antenna", help="fit the antenna pattern from a recorded stretch "
                                             "with the camera's distance",
                         description="Fit the target's heading pattern beside the path-loss "
                                     "law on a recorded session's camera-labelled stretch "
                                     "(or, with --spin, a recorded spin in place).")
    fit.add_argument("session", type=Path)
    fit.add_argument("--out", type=Path, help="antenna file (default SESSION/antenna.json)")
    fit.add_argument("--start", type=float, metavar="S", help="stretch start, session time")
    fit.add_argument("--end", type=float, metavar="S", help="stretch end, session time")
    fit.add_argument("--spin", action="store_true",
                     help="the stretch is a spin in place: no camera distance needed")
    _antenna_options(fit, turns_default=None)

    dump = sub.add_parser("dump", help="print what a raw.bin (or session) holds")
    dump.add_argument("file", type=Path, help="raw.bin or session directory")
    dump.add_argument("--summary", action="store_true", help="counts instead of messages")
    dump.add_argument("--json", action="store_true", help="JSON (lines) instead of text")

    reb = sub.add_parser("rebuild", help="re-derive ticks.csv from raw.bin and camera.csv")
    reb.add_argument("session", type=Path)

    cal = sub.add_parser("calibrate", help="pixel->metre homography from the 4 arena corners",
                         description="Mark the corners where reference nodes 1..4 stand, in "
                                     "that order: click them in a frame from --camera, or "
                                     "pass --points (headless).")
    cal.add_argument("--camera", help="device index or video file (its first frame is used; "
                                      "optional with --points: it gives the preview and "
                                      "the image size)")
    cal.add_argument("--points", nargs=4, metavar="U,V", help="corner pixels of nodes 1..4")
    cal.add_argument("--layout", type=Path, help="layout JSON (default: the paper's layout)")
    cal.add_argument("--out", type=Path, default=Path("cal.json"),
                     help="calibration JSON to write (a .png preview goes next to it)")
    cal.add_argument("--marker", action="append", metavar="NODE=ID",
                     help="target NODE carries ArUco marker ID (DICT_4X4_50; repeatable); "
                          "the recorder follows the first target's marker, any single "
                          "marker in view without one")

    mark = sub.add_parser("marker", help="write a printable ArUco marker (PNG)",
                          description="The marker a robot carries (docs/recording.md: print "
                                      "it so the black square is 200 mm across).")
    mark.add_argument("id", type=int, help="marker id, 0..49 (DICT_4X4_50)")
    mark.add_argument("--out", type=Path, help="PNG to write (default: marker_ID.png)")

    imp = sub.add_parser("import-sankhe2019", help="convert the authors' CSV files to sessions",
                         description="Their sorted files (distance, dt, T, rssi_0..4) or their "
                                     "raw logs (x,y,angle,ID,dt,T,obj0,rssi0,...), told apart "
                                     "by the header. A raw log gives one session per run of "
                                     "increasing T (DIR itself for one run, DIR/run1, "
                                     "DIR/run2, ... for several) and counts the rows its "
                                     "rules refuse (docs/recording.md).")
    imp.add_argument("csv", type=Path, help="one of their CSV files, or a folder of them "
                                            "(one session, or one folder of runs, per file "
                                            "under --out)")
    imp.add_argument("--out", type=Path, required=True, help="session directory to write")
    imp.add_argument("--name", help="session name (default: the file's stem)")
    imp.add_argument("--router", type=_cm_point, default=ROUTER_CM, metavar="X,Y",
                     help="raw logs: where the router stands, cm in the camera frame; the "
                          "distance is computed from it (default: %(default)s, the authors')")
    imp.add_argument("--row-interval", type=float, metavar="S",
                     help="sorted files: seconds between rows (their T and dt are not the "
                          "rows' times; default: the released file's true mean step, 0.220 / "
                          "0.216 / 1.28 s, else estimated from dt)")
    return parser


def _cm_point(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not X,Y in cm") from None
    if not all(math.isfinite(v) for v in (x, y)):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return x, y


def _record_options(rec: argparse.ArgumentParser) -> None:
    rec.add_argument("--out", type=Path, required=True, help="new session directory")
    rec.add_argument("--port", help="serial device, glob (/dev/serial/by-id/*CP210x*), pyserial "
                                    "URL (socket://host:port, rfc2217://, loop://) or a raw.bin "
                                    "to replay; omitted: find the coordinator by USB VID:PID "
                                    "and HELLO")
    rec.add_argument("--baud", type=int, default=DEFAULT_BAUD, help="serial baud rate")
    rec.add_argument("--layout", type=Path, help="JSON with `wap` and `nodes` as in "
                                                 "session.json (default: the paper's layout)")
    rec.add_argument("--camera", help="camera device index (0) or a video file")
    rec.add_argument("--calibration", type=Path, help="calibration JSON from `calibrate` "
                                                      "(needed with --camera)")
    rec.add_argument("--duration", type=bounded_float(0.0, SESSION_MAX_S, " s", low_ok=False),
                     metavar="S",
                     help="stop after S seconds of session time (a replay's: recorded time)")
    rec.add_argument("--speed", type=parse_speed, default=1.0,
                     help="replay speed when --port is a recording: a factor of real time, "
                          "or 'max' (as fast as possible)")
    rec.add_argument("--name", help="session name (default: the directory name)")
    rec.add_argument("--quiet", action="store_true", help="no live status line")
    rec.add_argument("--status-every", type=bounded_float(0.0, 3600.0, " s", low_ok=False),
                     metavar="S",
                     help="status line interval (default: 1 s on a terminal, 10 s otherwise)")


def _antenna_options(p: argparse.ArgumentParser, turns_default: float | None) -> None:
    p.add_argument("--heading-from", type=Path, metavar="FILE",
                   help="the robot's heading as JSON lines on the recording's clock (odometry, "
                        "a gyro log); without it a spin assumes a steady turn")
    p.add_argument("--turns", type=float, default=turns_default,
                   help="full turns made over the stretch, for the steady-turn assumption")
    p.add_argument("--target", type=int, help="the target node (default: the only one)")
    p.add_argument("--order", type=int, default=2, choices=(1, 2, 3),
                   help="harmonics in the pattern")


def _run_antenna(args: argparse.Namespace, session: Path, out: Path | None,
                 with_distance: bool, start: float | None = None,
                 end: float | None = None) -> int:
    from host.collect.spin import calibrate_antenna

    if args.turns is not None and not args.turns > 0:
        raise SessionError(f"--turns must be > 0, got {args.turns}")
    result = calibrate_antenna(session, out, args.target, args.heading_from, args.turns,
                               with_distance, start, end, args.order)
    for line in result.lines():
        print(line)
    return 0


def _run_spin(args: argparse.Namespace) -> int:
    status = _run_record(args)
    if status:
        return status
    return _run_antenna(args, args.out, None, with_distance=False)


def _run_fit_antenna(args: argparse.Namespace) -> int:
    return _run_antenna(args, args.session, args.out, with_distance=not args.spin,
                        start=args.start, end=args.end)


def _run_record(args: argparse.Namespace) -> int:
    from host.collect.record import RecordOptions, record
    from host.collect.status import WRITE_FAILED

    summary = record(RecordOptions(
        out=args.out, port=args.port, baud=args.baud, layout=args.layout, camera=args.camera,
        calibration=args.calibration, duration_s=args.duration, speed=args.speed,
        name=args.name, quiet=args.quiet, status_interval_s=args.status_every))
    for line in summary.lines():
        print(line, file=sys.stderr)
    return EXIT_WRITE_FAILED if summary.stopped_by == WRITE_FAILED else 0


def _run_dump(args: argparse.Namespace) -> int:
    from host.collect.dump import print_messages, print_summary, summary

    if args.summary:
        info = summary(args.file)
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            print_summary(info, sys.stdout)
    else:
        print_messages(args.file, sys.stdout, as_json=args.json)
    return 0


def _run_rebuild(args: argparse.Namespace) -> int:
    from host.collect.rebuild import rebuild_session

    rep = rebuild_session(args.session)
    delay = f", median USB delay {rep.median_delay_ms} ms" if rep.median_delay_ms else ""
    print(f"{args.session}: {rep.ticks} ticks from {rep.valid_readings} valid readings "
          f"({rep.readings} total), {rep.camera_samples} camera fixes "
          f"({rep.camera_headings} with a heading"
          + (f", {rep.camera_outside_arena} outside the arena, ignored"
             if rep.camera_outside_arena else "") + "), "
          f"{rep.clock_segments} clock segment(s){delay}")
    for line in rep.damage:  # damaged records skipped (with offsets), times, torn tail
        print(f"  raw.bin: {line}")
    return 0


def _run_calibrate(args: argparse.Namespace) -> int:
    from host.collect.calibrate import calibrate, parse_marker_flags
    from host.collect.inputs import load_layout

    _, nodes = load_layout(args.layout)
    markers = parse_marker_flags(args.marker, nodes)
    result = calibrate(args.camera, args.points, nodes, args.out, markers)
    preview = f"; preview {result.preview}" if result.preview else ""
    print(f"wrote {args.out}: homography from pixels "
          f"{list(result.calibration.pixel_points)}{preview}")
    if result.note:
        print(f"note: {result.note}", file=sys.stderr)
    return 0


def _run_marker(args: argparse.Namespace) -> int:
    from host.collect.calibrate import write_marker_png
    from host.link.marker import MARKER_SIDE_M

    out = write_marker_png(args.id, args.out or Path(f"marker_{args.id}.png"))
    print(f"wrote {out}: print it so the black square is {MARKER_SIDE_M * 1000:.0f} mm "
          "across, and mount it flat on the robot, its top edge to the front")
    return 0


def _run_import(args: argparse.Namespace) -> int:
    from host.core.sankhe2019 import import_any
    from host.core.session import load_session

    if args.csv.is_dir():  # the whole folder: one session per CSV under --out
        files = sorted(args.csv.glob("*.csv"))
        if not files:
            raise SessionError(f"{args.csv}: no CSV files to import")
        targets = [(f, args.out / f.stem, None) for f in files]
    else:
        targets = [(args.csv, args.out, args.name)]
    for csv_path, out, name in targets:
        result = import_any(csv_path, out, name=name, row_interval_s=args.row_interval,
                            router_cm=args.router)
        if isinstance(result, Path):
            session = load_session(result)
            print(f"imported {csv_path} -> {out}: {len(session.ticks)} rows, "
                  f"tick {session.meta.tick_s} s, rows spaced "
                  f"{session.meta.extra['row_interval_s']} s apart (approximate times: "
                  f"{session.meta.extra['row_interval_source']})")
            continue
        for directory, rows, span in result.sessions:
            print(f"imported {csv_path} -> {directory}: {rows} rows, {span:.1f} s")
        refused = ", ".join(f"{n} {reason}" for reason, n in sorted(result.refused.items()))
        print(f"{csv_path}: {result.rows_read} rows read, {result.kept} kept, "
              f"{result.rows_read - result.kept} refused" + (f" ({refused})" if refused else ""))
    return 0


HANDLERS = {"record": _run_record, "spin": _run_spin, "fit-antenna": _run_fit_antenna,
            "dump": _run_dump, "rebuild": _run_rebuild, "calibrate": _run_calibrate,
            "marker": _run_marker, "import-sankhe2019": _run_import}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in COMMANDS and argv[0] not in ("-h", "--help", "--version"):
        argv.insert(0, "record")  # `python -m host.collect --port ...` records
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return run_tool(TOOL, lambda: HANDLERS[args.command](args))


if __name__ == "__main__":
    sys.exit(main())

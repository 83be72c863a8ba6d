"""`python -m host.infer --onnx models/lstm.onnx [SOURCE]`: live distance estimates.

Sources: `--port PORT` (a device path, a glob, a pyserial URL, or `auto` to find
the coordinator among USB serial adapters; repeat `--port` to read several
coordinators at once, one estimate stream per target across all of them and still
one onnxruntime call per tick), `--replay RECORDING` (a session
directory or a raw.bin file; real time, `--speed X` or `--speed max`), `--sim` (a
fresh simulated session pushed through the firmware's SIL build). With no
source the bundled demo recording is replayed in real time: a new session in a
furniture layout the shipped model was trained on (simulated day 0, seed 11),
the way a lab uses it in its own room. `--sim` defaults to day 3, a layout the
model never saw (its "new room" case; see models/README.md).

Live outputs besides the terminal (docs/integration.md): `--mqtt URL [--site NAME]
[--mqtt-rate HZ]` publishes each target's state with Home Assistant discovery, `--web
[HOST:]PORT` serves a live page (loopback unless HOST is given).

On a terminal the estimates are one status line per target, redrawn in place under
a legend; piped, or with `--lines`, every tick prints its full line per target. The
summary at the end goes to stdout (to stderr with `--json`, whose stdout is JSON only).

Garbage is refused: a reading outside the chip's range (-100..-1 dBm; +31 is the
ESP8266's failure value) is never used whatever its flags, readings from nodes the
model has no place for (and targets the layout does not list: a recording's
session.json, a port's `--layout FILE`) are ignored and counted in the summary, and
a recording that cannot supply every reference node the model needs is refused
before the loop starts; a port, once no valid reading from one of them has come
within `--node-wait` seconds.
`p=` on each line is the model's softmax score of the printed bin: not calibrated,
so not the chance that the distance lies in that bin.

Exit status: 0 at the end of a recording or on Ctrl-C, 2 for a model file, a
source, a broker URL or a web address that cannot be used (one line on stderr,
before any data is read, or after --node-wait for a port).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from host.core.cli import make_parser, parse_speed, positive_float, positive_int, run_tool
from host.core.defaults import HEADING_MAX_AGE_S, MAX_AGE_S, NODE_WAIT_S, STALE_AFTER_S
from host.core.limits import SESSION_MAX_S, bounded_float
from host.link.detect import DEFAULT_BAUD
from host.runtime import live
from host.runtime.inference import note, run_inference, scratch_directory
from host.sim.sil_recording import DEMO_RECORDING, simulate_recording

DEFAULT_MODEL = Path("models/lstm.onnx")

TOOL = "host.infer"
_seconds = bounded_float(0.0, 3600.0, " s", low_ok=False)  # an hour's silence: no window


def build_parser() -> argparse.ArgumentParser:
    p = make_parser(TOOL, __doc__)
    p.add_argument("--onnx", type=Path, default=DEFAULT_MODEL,
                   help="exported model (python -m export)")
    add_source_arguments(p)
    add_estimate_arguments(p)
    add_heading_arguments(p)
    add_output_arguments(p)
    live.add_arguments(p)  # --mqtt, --site, --mqtt-rate, --mqtt-raw, TLS, --web
    add_sim_arguments(p)
    return p


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    """What to read (a port, a recording, a simulation) and how fast."""
    src = p.add_mutually_exclusive_group()
    src.add_argument("--port", action="append", metavar="PORT",
                     help="serial device, glob or pyserial URL; 'auto' to detect. Repeat "
                          "for several coordinators: a target on the k-th extra port "
                          "(k = 1, 2, ...) is numbered k*256 + its id")
    src.add_argument("--replay", type=Path, metavar="RECORDING",
                     help="session directory or raw.bin to play back")
    src.add_argument("--sim", action="store_true",
                     help="simulate a session (host.sim + firmware SIL) and play it back")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=parse_speed, default=1.0,
                      help="replay speed: a factor of real time, or 'max' (as fast as "
                           "possible)")
    pace.add_argument("--fast", action="store_true",
                      help="deprecated: the same as --speed max")
    p.add_argument("--baud", type=positive_int, default=DEFAULT_BAUD, help="serial baud rate")
    p.add_argument("--layout", type=Path, metavar="FILE",
                   help="with --port: the room's layout (`wap` and `nodes` as in "
                        "session.json, the file `host.collect record --layout` takes): only "
                        "its targets are estimated, any other target is ignored and counted, "
                        "and the web view draws its nodes (default: every target on sight; "
                        "a recording's layout is its session.json)")
    p.add_argument("--node-wait", type=_seconds, default=NODE_WAIT_S,
                   metavar="S", help="a port that has not given a valid reading from every "
                   "reference node the model needs this long after the first tick is "
                   "refused (exit 2)")


def add_estimate_arguments(p: argparse.ArgumentParser) -> None:
    """When a window gives an estimate, and which estimate is printed."""
    p.add_argument("--stale-after", type=_seconds, default=STALE_AFTER_S,
                   metavar="S", help="a node silent this long marks estimates degraded")
    p.add_argument("--max-age", type=_seconds, default=MAX_AGE_S, metavar="S",
                   help="a window holding older data gives no estimate")
    p.add_argument("--no-track", action="store_true",
                   help="print the model's arg-max per window instead of the forward "
                        "filter's estimate (host.estimation.tracker)")
    p.add_argument("--interval", type=bounded_float(0.0, 1.0, low_ok=False), default=None,
                   metavar="P",
                   help="stated central interval of the filtered estimate (default: the "
                        "model's, else 0.8)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="onnxruntime intra-op threads (default: all cores)")


def add_heading_arguments(p: argparse.ArgumentParser) -> None:
    """A robot's heading from outside, beside its boards' gyros."""
    p.add_argument("--heading-from", metavar="FILE|-|mqtt|camera",
                   help="a robot's own heading as well as its boards' gyros: a JSON-lines "
                        "file on the recording's clock, '-' for a live stream on stdin, "
                        "'mqtt' for wifi-distance/<site>/<target>/heading on the --mqtt "
                        "broker, or 'camera' for a replayed session's camera.csv headings "
                        "(docs/integration.md)")
    p.add_argument("--heading-max-age", type=positive_float, default=HEADING_MAX_AGE_S,
                   metavar="S", help="a heading older than this is not used")
    p.add_argument("--antenna", type=Path, metavar="FILE",
                   help="the target's heading pattern fitted by `python -m host.collect spin` "
                        "(antenna.json), used instead of learning it as the session runs")
    p.add_argument("--target-group", action="append", default=[], metavar="ID,ID[,...]",
                   help="boards on one robot fused as one target named by the first id "
                        "(repeat for several robots; a recording's session.json may carry "
                        "them as \"extra\": {\"target_groups\": [[0, 5]]})")


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    """Where the estimates go besides the live outputs."""
    p.add_argument("--json", action="store_true", help="JSON lines on stdout instead of text")
    p.add_argument("--lines", action="store_true",
                   help="on a terminal too, a full line per target per tick (instead of "
                        "one status line per target redrawn in place)")
    p.add_argument("--out", type=Path, metavar="FILE.csv", help="also write every row as CSV")
    p.add_argument("--force", action="store_true", help="let --out replace an existing file")
    p.add_argument("--quiet", action="store_true", help="no per-tick lines, summary only")


def add_sim_arguments(p: argparse.ArgumentParser) -> None:
    sim = p.add_argument_group("--sim options")
    sim.add_argument("--sim-day", type=int, default=3,
                     help="furniture layout (day) 0-15 (the default is a layout the "
                          "shipped model was NOT trained on, so expect it to do no better "
                          "than the constant; days 0-2 and 4-11 are the trained layouts)")
    sim.add_argument("--sim-minutes", type=bounded_float(0.0, SESSION_MAX_S / 60, " min",
                                                         low_ok=False),
                     default=1.0, help="session length")
    sim.add_argument("--sim-seed", type=int, default=7, help="session seed")
    sim.add_argument("--sim-targets", type=positive_int, default=1,
                     help="target nodes (ids 0, 5, 6 ...)")


def infer(args: argparse.Namespace) -> int:
    """The recording to replay (a --sim one made first), then the runtime's run."""
    try:
        with scratch_directory() as scratch:
            if args.port is not None:
                return run_inference(args, None)
            if args.sim:
                return run_inference(args, lambda: simulate_recording(
                    Path(scratch) / "sim", day=args.sim_day, minutes=args.sim_minutes,
                    seed=args.sim_seed, targets=args.sim_targets))
            return run_inference(args, args.replay if args.replay is not None else DEMO_RECORDING)
    except KeyboardInterrupt:  # Ctrl-C while loading or simulating: nothing to summarise
        note("interrupted")
        return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_tool(TOOL, lambda: infer(args))


if __name__ == "__main__":
    sys.exit(main())

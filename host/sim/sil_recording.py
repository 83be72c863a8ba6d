"""A replayable recording made without hardware: simulator session -> firmware SIL -> raw.bin.

`host.sim session` writes the world's per-node RSSI traces and the camera track;
the firmware's software-in-the-loop build (`make sil`) runs the real node and
coordinator sources on those traces and writes the coordinator's serial bytes
as raw.bin. The result is a session directory like any recorded one, which is
how the bundled demo recording is made (`make demo-data`) and what
`python -m host.infer --sim` plays back.

The demo is the product's real use: a lab trains on recordings of its own room and
then runs live in it. So it is a new session (seed 11; the shipped model's training
sessions use seeds 100 + 10 * day + k) in a furniture layout the model was trained on
(day 0):

    python -m host.sim.sil_recording --out host/data/demo --day 0 --minutes 1.5 --seed 11
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from host.core.errors import WifiDistanceError

REPO = Path(__file__).resolve().parents[2]
DEFAULT_SIL = REPO / "firmware" / "build" / "sil" / "rssi_sil"


class SimulationError(WifiDistanceError, RuntimeError):
    """The simulator or the SIL binary failed or is missing (one-line message)."""


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SimulationError(f"{what} failed (exit {proc.returncode}): {tail}")


def simulate_recording(out: Path, day: int, minutes: float, seed: int, targets: int = 1,
                       sil: Path = DEFAULT_SIL) -> Path:
    """Write a session with raw.bin into `out` (replaced if it exists); returns `out`."""
    if not sil.is_file():
        raise SimulationError(f"{sil}: the SIL binary is not built (run `make sil`)")
    if targets < 1:
        raise SimulationError(f"need at least one target, got {targets}")
    _run([sys.executable, "-m", "host.sim", "session", "--out", str(out), "--day", str(day),
          "--minutes", str(minutes), "--seed", str(seed), "--targets", str(targets - 1),
          "--force"], "host.sim session")
    raw = out / "raw.bin"
    raw.unlink(missing_ok=True)
    _run([str(sil), "--trace", str(out / "traces.csv"), "--out", str(raw), "--seed", str(seed),
          "--summary-json", str(out / "sil_summary.json")], "rssi_sil")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m host.sim.sil_recording", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="session directory to (re)write")
    p.add_argument("--day", type=int, default=0,
                   help="simulated furniture layout 0-15 (default %(default)s: the demo's, "
                        "trained on; days 3 and 12-15 were not)")
    p.add_argument("--minutes", type=float, default=1.5, help="default %(default)s")
    p.add_argument("--seed", type=int, default=11,
                   help="session seed: robot path, drift, noise (default %(default)s)")
    p.add_argument("--targets", type=int, default=1, help="target nodes in total")
    p.add_argument("--sil", type=Path, default=DEFAULT_SIL, help="rssi_sil binary")
    args = p.parse_args(argv)
    try:
        out = simulate_recording(args.out, args.day, args.minutes, args.seed, args.targets,
                                 args.sil)
    except SimulationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in out.iterdir())
    print(f"wrote {out}: day {args.day}, {args.minutes:g} min, seed {args.seed}, "
          f"{args.targets} target(s), {size / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())

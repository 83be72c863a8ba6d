"""`python -m host.bench rawlog`: how much of a damaged raw.bin the reader recovers.

The bundled demo recording's records are written out in format 2 (and, for
comparison, format 1), then damaged many times over, one mutation per trial:
a flipped bit, 1-16 overwritten bytes, 400 inserted random bytes, 1-64 deleted
bytes, or a cut at a random offset (the torn tail a crash leaves). Each damaged
file is read back and its records compared with the originals:

- recovered: records read back intact, as a share of those the mutation did not touch;
- lost: intact records the reader did not return (a good resync loses none);
- skips: damaged stretches the reader reported; torn: torn tails reported;
- undetected: records returned that are not byte-for-byte ones that were written
  (a payload or time silently changed). This must be 0 for format 2.
"""

from __future__ import annotations

import random
import tempfile
import time
from pathlib import Path

from host.core.cli import make_parser
from host.link.rawlog import (
    _HEADER,
    MAGIC,
    MAGIC_V1,
    RawRecord,
    encode_record,
    read_raw_log,
)

DEMO = Path(__file__).resolve().parent.parent / "data" / "demo" / "raw.bin"
MUTATIONS = ("bitflip", "overwrite", "insert400", "delete", "truncate")


def _encode(records: list[RawRecord], version: int) -> tuple[bytes, list[tuple[int, int]]]:
    """The file's bytes and each record's (start, end) span."""
    parts, spans, pos = [MAGIC if version == 2 else MAGIC_V1], [], len(MAGIC)
    for r in records:
        body = (encode_record(r.t_s, r.kind, r.payload) if version == 2
                else _HEADER.pack(len(r.payload), r.t_s, r.kind) + r.payload)
        parts.append(body)
        spans.append((pos, pos + len(body)))
        pos += len(body)
    return b"".join(parts), spans


def _mutate(data: bytes, kind: str, rng: random.Random) -> tuple[bytes, int, int]:
    """Damaged bytes and the original byte range [lo, hi) the damage touched."""
    lo = rng.randrange(len(MAGIC), len(data))
    if kind == "bitflip":
        out = bytearray(data)
        out[lo] ^= 1 << rng.randrange(8)
        return bytes(out), lo, lo + 1
    if kind == "overwrite":
        n = rng.randint(1, 16)
        return data[:lo] + rng.randbytes(n) + data[lo + n:], lo, lo + n
    if kind == "insert400":
        return data[:lo] + rng.randbytes(400) + data[lo:], lo, lo + 1
    if kind == "delete":
        n = rng.randint(1, 64)
        return data[:lo] + data[lo + n:], lo, lo + n
    return data[:lo], lo, len(data)  # truncate


def _trial(records: list[RawRecord], spans: list[tuple[int, int]], data: bytes, kind: str,
           rng: random.Random, path: Path) -> dict[str, int]:
    damaged, lo, hi = _mutate(data, kind, rng)
    path.write_bytes(damaged)
    got = read_raw_log(path)
    original = {(r.t_s, r.kind, r.payload) for r in records}
    untouched = sum(1 for s, e in spans if e <= lo or s >= hi)
    returned = [(r.t_s, r.kind, r.payload) for r in got.records]
    intact = sum(1 for r in returned if r in original)
    return {"untouched": untouched, "intact": min(intact, untouched),
            "lost": max(0, untouched - intact), "skips": len(got.skips),
            "torn": int(got.ignored_trailing_bytes > 0),
            "undetected": sum(1 for r in returned if r not in original)}


def main(argv: list[str]) -> int:
    p = make_parser("host.bench rawlog", __doc__)
    p.add_argument("--trials", type=int, default=100, help="mutations per kind and format")
    p.add_argument("--records", type=int, default=2000,
                   help="records of the demo recording to use")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    records = read_raw_log(DEMO).records[:args.records]
    rng = random.Random(args.seed)
    print(f"raw.bin fuzz: {len(records)} records of {DEMO.parent.name}, {args.trials} "
          f"trials per mutation and format, seed {args.seed}")
    print(f"{'format':>6} {'mutation':>10} {'trials':>7} {'recovered':>10} {'lost':>6} "
          f"{'skips':>6} {'torn':>5} {'undetected':>11} {'ms/read':>8}")
    worst_v2 = 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "raw.bin"
        for version in (2, 1):
            data, spans = _encode(records, version)
            for kind in MUTATIONS:
                totals = dict.fromkeys(("untouched", "intact", "lost", "skips", "torn",
                                        "undetected"), 0)
                t0 = time.perf_counter()
                for _ in range(args.trials):
                    for key, value in _trial(records, spans, data, kind, rng, path).items():
                        totals[key] += value
                ms = (time.perf_counter() - t0) * 1000 / max(1, args.trials)
                share = totals["intact"] / totals["untouched"] if totals["untouched"] else 1.0
                if version == 2:
                    worst_v2 = max(worst_v2, totals["undetected"])
                print(f"{version:>6} {kind:>10} {args.trials:>7} {share:>10.2%} "
                      f"{totals['lost']:>6} {totals['skips']:>6} {totals['torn']:>5} "
                      f"{totals['undetected']:>11} {ms:>8.1f}")
    print(f"format 2 undetected corruptions: {worst_v2} (must be 0)")
    return 0 if worst_v2 == 0 else 1

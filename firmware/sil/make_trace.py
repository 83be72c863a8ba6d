"""Write a small deterministic RSSI trace for the SIL (t_s,node_id,rssi_dbm).

A stand-in for host.sim's traces.csv that needs nothing but the standard
library, so `make test-data` can regenerate tests/data byte for byte anywhere.
The target drives lawnmower passes across the authors' arena; each node's RSSI
follows a log-distance path loss from the WAP with a little noise, refreshed
on the WAP's beacons (102.4 ms) as WiFi.RSSI() is.
"""

from __future__ import annotations

import argparse
import math
import random
from pathlib import Path

WAP = (0.0, 1.376)
REFERENCES = {1: (2.28, -1.476), 2: (2.28, 1.376), 3: (-1.868, -1.476), 4: (-1.868, 1.376)}
BEACON_S = 0.1024


def robot_position(t_s: float, phase: float) -> tuple[float, float]:
    """Lawnmower sweeps: 0.2 m/s passes along x, stepping 0.4 m in y."""
    span_x, pass_s = 3.6, 18.0
    k, u = divmod(t_s / pass_s + phase, 1.0)
    x = -1.8 + span_x * (u if int(k) % 2 == 0 else 1.0 - u)
    y = -1.2 + 0.4 * (int(k) % 6)
    return x, y


def path_loss_dbm(p: tuple[float, float], rng: random.Random, sigma_db: float) -> int:
    d = max(0.3, math.dist(p, WAP))
    return max(-95, min(-20, round(-40.0 - 25.0 * math.log10(d) + rng.gauss(0.0, sigma_db))))


def write_trace(out: Path, seconds: float, targets: int, seed: int) -> int:
    rng = random.Random(seed)
    ids = [0, 1, 2, 3, 4] + list(range(5, 5 + targets - 1))
    rows = []
    for node in ids:
        offset = rng.uniform(0.0, BEACON_S)
        for k in range(int((seconds + 1.0) / BEACON_S) + 1):
            t = k * BEACON_S + offset - BEACON_S
            if node in REFERENCES:
                rssi = path_loss_dbm(REFERENCES[node], rng, 1.2)
            else:
                rssi = path_loss_dbm(robot_position(max(t, 0.0), 0.37 * node), rng, 4.0)
            rows.append((round(max(t, 0.0), 4), node, rssi))
    rows.sort()
    with out.open("w", newline="\n") as f:
        f.write("t_s,node_id,rssi_dbm\n")
        f.writelines(f"{t:.4f},{node},{rssi}\n" for t, node, rssi in rows)
    return len(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="CSV file to write")
    parser.add_argument("--seconds", type=float, default=30.0, help="trace length (default 30)")
    parser.add_argument("--targets", type=int, default=1,
                        help="number of target nodes: id 0, then 5, 6, ... (default 1)")
    parser.add_argument("--seed", type=int, default=7, help="random seed (default 7)")
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    n = write_trace(args.out, args.seconds, args.targets, args.seed)
    print(f"wrote {n} rows to {args.out}")


if __name__ == "__main__":
    main()

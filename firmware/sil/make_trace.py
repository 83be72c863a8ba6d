"""Write a small deterministic RSSI trace for the SIL (t_s,node_id,rssi_dbm).

With --headings FILE, also the targets' true headings for the SIL's simulated
gyro (t_s,node_id,heading_deg in continuous degrees; `rssi_sil --gyro FILE`): still for the first
5 s (the gyro's calibration at rest), then straight runs, turns of 90 or 180
degrees at 30-90 deg/s, stops, slow arcs and weaves, drawn from the seed.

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


def heading_rows(seconds: float, rng: random.Random) -> list[tuple[float, float]]:
    """(t_s, heading_deg) corners of one robot's heading, linear between them."""
    t, h = 0.0, rng.uniform(0.0, 360.0)
    rows = [(t, h), (5.0, h)]
    t = 5.0
    while t < seconds:
        kind = rng.choices(["straight", "turn", "stop", "arc", "weave"], [4, 4, 1, 1, 1])[0]
        if kind in ("straight", "stop"):
            t += rng.uniform(8.0, 20.0) if kind == "straight" else rng.uniform(3.0, 10.0)
            rows.append((t, h))
        elif kind == "turn":
            angle = rng.choice([-180.0, -90.0, 90.0, 180.0])
            t += abs(angle) / rng.uniform(30.0, 90.0)
            h += angle
            rows.append((t, h))
        elif kind == "arc":
            rate, span = rng.choice([-1, 1]) * rng.uniform(3.0, 8.0), rng.uniform(10.0, 20.0)
            t += span
            h += rate * span
            rows.append((t, h))
        else:  # a weave: +-20 degrees over 6 s periods, sampled every 0.1 s
            t0, h0 = t, h
            for k in range(1, 121):
                rows.append((t0 + 0.1 * k, h0 + 20.0 * math.sin(2 * math.pi * 0.1 * k / 6.0)))
            t, h = rows[-1]
    return rows


def write_headings(out: Path, seconds: float, targets: int, seed: int) -> int:
    rng = random.Random(seed * 7919 + 1)
    ids = [0] + list(range(5, 5 + targets - 1))
    n = 0
    with out.open("w", newline="\n") as f:
        f.write("t_s,node_id,heading_deg\n")
        for node in ids:
            for t, h in heading_rows(seconds + 1.0, rng):
                f.write(f"{t:.4f},{node},{h:.4f}\n")  # continuous: never wrapped
                n += 1
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="CSV file to write")
    parser.add_argument("--seconds", type=float, default=30.0, help="trace length (default 30)")
    parser.add_argument("--targets", type=int, default=1,
                        help="number of target nodes: id 0, then 5, 6, ... (default 1)")
    parser.add_argument("--seed", type=int, default=7, help="random seed (default 7)")
    parser.add_argument("--headings", type=Path, default=None,
                        help="also write the targets' true headings here (rssi_sil --gyro)")
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    n = write_trace(args.out, args.seconds, args.targets, args.seed)
    print(f"wrote {n} rows to {args.out}")
    if args.headings is not None:
        n = write_headings(args.headings, args.seconds, args.targets, args.seed)
        print(f"wrote {n} heading rows to {args.headings}")


if __name__ == "__main__":
    main()

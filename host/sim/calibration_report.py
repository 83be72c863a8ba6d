"""The calibration evidence in docs/simulator.md: a table of real vs simulated
statistics and the plots (RSSI against distance, the four days' shadowing, traces).

`python -m host.sim report --real ../shared/datasets/sankhe2019 --img-dir docs/img`
imports the authors' sessions into a temporary folder, simulates the default
session, prints the Markdown table and writes the PNGs.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from host.core.roles import ROLES  # noqa: E402
from host.core.sankhe2019 import import_sankhe2019  # noqa: E402
from host.core.session import Session, load_session  # noqa: E402
from host.sim.generate import build_world, simulate  # noqa: E402
from host.sim.scenario import Scenario, load_scenario  # noqa: E402
from host.sim.session_files import write_sim_session  # noqa: E402
from host.sim.stats import (  # noqa: E402
    STAT_NAMES,
    SessionStats,
    bands,
    check_against,
    resample,
    session_stats,
)

REAL_FILES = ("31-05_2_sorted.csv", "31-05_3_sorted.csv", "pos1_sorted.csv")
_BIN_EDGES = np.arange(0.6, 3.7, 0.2)


def _row(label: str, interval: float, node: int, values: list[float]) -> str:
    cells = " | ".join(f"{v:.3f}" if abs(v) < 10 else f"{v:.2f}" for v in values)
    return f"| {label} | {interval:.2f} | {node} | {cells} |"


def stats_table(real: list[SessionStats], sim: Session) -> str:
    """Markdown: each real session, the simulated one at each real interval, the bands."""
    head = "| session | row s | node | " + " | ".join(STAT_NAMES) + " |"
    lines = [head, "|" + "---|" * (3 + len(STAT_NAMES))]
    for s in real:
        for n in s.nodes:
            lines.append(_row(s.name, s.row_interval_s, n.node_id,
                              [getattr(n, k) for k in STAT_NAMES]))
    checks = check_against(sim, real)
    for interval in sorted({c.interval_s for c in checks}):
        stats = session_stats(sim, interval)
        for n in stats.nodes:
            mine = {c.stat: c for c in checks
                    if c.interval_s == interval and c.node_id == n.node_id}
            cells = []
            for k in STAT_NAMES:
                mark = "" if mine[k].ok else " ✗"
                cells.append(f"**{getattr(n, k):.3f}**{mark}")
            lines.append(f"| sim (default) | {interval:.2f} | {n.node_id} | "
                         + " | ".join(cells) + " |")
    limits = bands(real)
    for role in ROLES:
        cells = [f"[{limits[(role, k)][0]:.3f}, {limits[(role, k)][1]:.3f}]" for k in STAT_NAMES]
        lines.append(f"| band ({role}) | | | " + " | ".join(cells) + " |")
    inside = sum(c.ok for c in checks)
    lines.append("")
    lines.append(f"{inside} of {len(checks)} simulated statistics lie inside the bands.")
    return "\n".join(lines)


# Days 0-3 are the testbed's own layouts, the ones this report calibrates; the default
# scenario's later days are extra furniture layouts for training the shipped model.
CALIBRATED_DAYS = 4


def calibrated_days(scenario: Scenario) -> range:
    return range(min(CALIBRATED_DAYS, len(scenario.days)))


def robustness_table(real: list[SessionStats], scenario: Scenario, minutes: float,
                     seeds: int = 5) -> str:
    """Markdown: for each role, statistic and interval, how many of days x seeds pass."""
    counts: dict[tuple[str, str, float], list[int]] = {}
    days = calibrated_days(scenario)
    runs = [(day, seed) for day in days for seed in range(seeds)]
    for day, seed in tqdm(runs, desc="days x seeds"):
        result = simulate(scenario, day, minutes, seed)
        session = Session(Path("."), result.meta, result.ticks)
        for c in check_against(session, real):
            hit = counts.setdefault((c.role, c.stat, c.interval_s), [0, 0])
            hit[0] += int(c.ok)
            hit[1] += 1
    intervals = sorted({k[2] for k in counts})
    head = "| role | statistic | " + " | ".join(f"inside @ {i:.2f} s" for i in intervals) + " |"
    lines = [head, "|" + "---|" * (2 + len(intervals))]
    for role in ROLES:
        for stat in STAT_NAMES:
            cells = [f"{counts[(role, stat, i)][0]}/{counts[(role, stat, i)][1]}"
                     for i in intervals]
            lines.append(f"| {role} | {stat} | " + " | ".join(cells) + " |")
    n = len(days) * seeds
    lines.append("")
    lines.append(f"({n} sessions: days 0-{len(days) - 1} x seeds 0-{seeds - 1}, "
                 f"{minutes:g} min each; reference counts are per node, 4 per session.)")
    return "\n".join(lines)


def _binned(d: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    idx = np.digitize(d, _BIN_EDGES)
    centres, means = [], []
    for i in range(1, len(_BIN_EDGES)):
        sel = idx == i
        if sel.sum() > 30:
            centres.append(0.5 * (_BIN_EDGES[i - 1] + _BIN_EDGES[i]))
            means.append(x[sel].mean())
    return np.array(centres), np.array(means)


def plot_rssi_vs_distance(real: list[Session], sims: list[Session], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, group, title in ((axes[0], real, "real (authors' sessions)"),
                             (axes[1], sims, "simulated (default scenario, days 0-3)")):
        for s in group:
            t = resample(s.ticks, 0.12) if s.meta.source == "sim" else s.ticks
            x = t.rssi_dbm[:, t.column(0)].astype(float)
            ok = np.isfinite(x) & np.isfinite(t.distance_m) & (t.distance_m < 4.0)
            ax.scatter(t.distance_m[ok], x[ok], s=2, alpha=0.05)
            c, m = _binned(t.distance_m[ok], x[ok])
            ax.plot(c, m, "-o", ms=3, label=s.name)
        ax.set_title(title)
        ax.set_xlabel("camera distance target-WAP (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("target RSSI (dBm)")
    fig.suptitle("Target RSSI against distance: points and 0.2 m bin means")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_shadowing_days(scenario: Scenario, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.2))
    sigma = scenario.radio.shadowing_sigma_db
    for k, ax in enumerate(axes.ravel()):
        world = build_world(scenario, k)
        f = world.shadowing
        ny, nx = f.grid_db.shape
        extent = (f.origin[0], f.origin[0] + (nx - 1) * f.step_m,
                  f.origin[1], f.origin[1] + (ny - 1) * f.step_m)
        im = ax.imshow(-f.grid_db, origin="lower", extent=extent, cmap="RdBu",
                       interpolation="bilinear",
                       vmin=-2.5 * sigma, vmax=2.5 * sigma)
        a = scenario.arena
        ax.plot([a.x_min, a.x_max, a.x_max, a.x_min, a.x_min],
                [a.y_min, a.y_min, a.y_max, a.y_max, a.y_min], "k-", lw=1)
        for n in scenario.references:
            ax.plot(n.x_m, n.y_m, "ks", ms=5)
        ax.plot(*scenario.wap, "k^", ms=8)
        for ob in world.day.obstacles:
            r = ob.rect
            ax.fill([r.x_min, r.x_max, r.x_max, r.x_min], [r.y_min, r.y_min, r.y_max, r.y_max],
                    color="0.3", alpha=0.6)
        ax.set_title(f"day {k} (seed {world.day.seed})")
        ax.set_aspect("equal")
    fig.colorbar(im, ax=axes, shrink=0.8, label="shadowing gain (dB; minus the loss)")
    fig.suptitle("Shadowing field of each furniture layout (arena, nodes ■, WAP ▲, obstacles)")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_traces(real: Session, sim: Session, path: Path, seconds: float = 300.0) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for ax, s, label in ((axes[0], real, f"real: {real.name}"),
                         (axes[1], sim, "simulated, resampled to 0.12 s")):
        t = resample(s.ticks, 0.12) if s.meta.source == "sim" else s.ticks
        sel = (t.t_s >= t.t_s[0] + 60) & (t.t_s < t.t_s[0] + 60 + seconds)
        for j, node in enumerate(t.node_ids):
            ax.step(t.t_s[sel] - t.t_s[sel][0], t.rssi_dbm[sel, j], where="post", lw=1,
                    label=f"node {node}")
        ax.set_title(label)
        ax.set_ylabel("RSSI (dBm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=5)
    axes[1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build_report(real_dir: Path, img_dir: Path, minutes: float) -> str:
    img_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        real = [load_session(import_sankhe2019(real_dir / f, root / f[:-4])) for f in REAL_FILES]
        sims = [load_session(write_sim_session(
                    simulate(scenario, day, minutes, seed=0, name=f"sim day {day}"),
                    root / f"sim{day}")) for day in calibrated_days(scenario)]
        real_stats = [session_stats(s) for s in real]
        table = stats_table(real_stats, sims[0])
        table += "\n\n" + robustness_table(real_stats, scenario, minutes)
        plot_rssi_vs_distance(real, sims, img_dir / "sim_rssi_vs_distance.png")
        plot_shadowing_days(scenario, img_dir / "sim_shadowing_days.png")
        plot_traces(real[1], sims[0], img_dir / "sim_traces.png")
    return table

"""The calibration evidence in docs/simulator.md: a table of real vs simulated
statistics and the plots (RSSI against distance, the four days' shadowing, traces).

`python -m host.sim report --real ../shared/datasets/sankhe2019 --img-dir docs/img`
imports the authors' sessions into a temporary folder, computes every calibration
statistic per session (host.sim.stats), simulates every default session (days 0-15 x
5 seeds at the default length) and prints, in Markdown, each one's figures against the
real sessions' range, saying which fall outside; then writes the PNGs.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from host.core.errors import InputError, read_json_file  # noqa: E402
from host.core.sankhe2019 import import_any, import_sankhe2019  # noqa: E402
from host.core.sankhe2019_raw import RawImport  # noqa: E402
from host.core.session import Session, load_session  # noqa: E402
from host.sim.generate import build_world, simulate  # noqa: E402
from host.sim.heading_stats import BANDS, REAL_FIGURES, HeadingStats  # noqa: E402
from host.sim.scenario import Scenario, load_scenario  # noqa: E402
from host.sim.session_files import write_sim_session  # noqa: E402
from host.sim.stats import (  # noqa: E402
    ACCEPTANCE,
    CALIBRATION_INTERVAL_S,
    INTERVAL_DEPENDENT,
    LINK_STAT_NAMES,
    STAT_NAMES,
    SessionStats,
    bands,
    check_stats,
    link_lag_curve,
    resample,
    row_interval_s,
    session_stats,
    session_target,
)

REAL_FILES = ("31-05_2_sorted.csv", "31-05_3_sorted.csv", "pos1_sorted.csv")
_BIN_EDGES = np.arange(0.6, 3.7, 0.2)


def _fmt(v: float) -> str:
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def real_table(real: list[SessionStats]) -> str:
    """Markdown: every statistic of each real session at its own row interval."""
    head = "| session | row s | node | " + " | ".join(STAT_NAMES) + " |"
    lines = [head, "|" + "---|" * (3 + len(STAT_NAMES))]
    for s in real:
        for n in s.nodes:
            lines.append(f"| {s.name} | {s.row_interval_s:.2f} | {n.node_id} | "
                         + " | ".join(_fmt(getattr(n, k)) for k in STAT_NAMES) + " |")
    lines += ["", "| session | row s | " + " | ".join(LINK_STAT_NAMES) + " |",
              "|" + "---|" * (2 + len(LINK_STAT_NAMES))]
    for s in real:
        if s.link is not None:
            lines.append(f"| {s.name} | {s.row_interval_s:.2f} | "
                         + " | ".join(_fmt(getattr(s.link, k)) for k in LINK_STAT_NAMES) + " |")
    return "\n".join(lines)


def bands_table(limits: dict[tuple[str, str], tuple[float, float]]) -> str:
    lines = ["| role | statistic | band | from |", "|---|---|---|---|"]
    for (role, stat), (lo, hi) in sorted(limits.items()):
        source = ("issue 12's acceptance" if role == "target" and stat in ACCEPTANCE
                  else "the 0.12 s real sessions" if stat in INTERVAL_DEPENDENT
                  else "all three real sessions")
        lines.append(f"| {role} | {stat} | [{_fmt(lo)}, {_fmt(hi)}] | {source} |")
    return "\n".join(lines)


def simulated_stats(scenario: Scenario, day: int, seed: int, minutes: float) -> SessionStats:
    """One simulated session's statistics at the real 0.12 s row interval, its heading
    statistics from its camera track."""
    result = simulate(scenario, day, minutes, seed, name=f"day {day} seed {seed}")
    session = Session(Path("."), result.meta, result.ticks)
    return session_stats(session, CALIBRATION_INTERVAL_S,
                         camera=(result.camera.t_s, result.camera.heading_deg))


def sweep_rows(scenario: Scenario, days: range, seeds: range, minutes: float,
               progress: bool = True) -> list[tuple[int, int, SessionStats]]:
    """Every (day, seed) session's statistics at the real 0.12 s row interval."""
    runs = [(day, seed) for day in days for seed in seeds]
    return [(day, seed, simulated_stats(scenario, day, seed, minutes))
            for day, seed in tqdm(runs, desc="days x seeds", disable=not progress)]


SHIPPED_RECIPE = Path(__file__).resolve().parents[2] / "models" / "recipes" / "shipped.json"


def training_sessions(recipe: Path = SHIPPED_RECIPE) -> list[tuple[int, int, float]]:
    """(day, seed, minutes) of the recipe's training sessions, by host.release.recipe's
    rule (session k of day D: seed seed_base + seed_per_day * D + k), read here because
    host.release sits beside host.sim and imports it."""
    raw = read_json_file(recipe)
    spec = raw.get("train_sessions") if isinstance(raw, dict) else None
    if not isinstance(spec, dict):
        raise InputError("no train_sessions object", recipe)
    minutes = spec["minutes_per_day"] / spec["sessions_per_day"]
    return [(day, spec["seed_base"] + spec["seed_per_day"] * day + k, minutes)
            for day in spec["days"] for k in range(spec["sessions_per_day"])]


def training_rows(scenario: Scenario, progress: bool = True
                  ) -> list[tuple[int, int, SessionStats]]:
    """The statistics of every training session of the shipped model's recipe."""
    runs = training_sessions() if SHIPPED_RECIPE.is_file() else []
    return [(day, seed, simulated_stats(scenario, day, seed, minutes))
            for day, seed, minutes in tqdm(runs, desc="training sessions",
                                           disable=not progress)]


def _heading_cells(h: HeadingStats | None) -> str:
    if h is None:
        return "| no heading | | | | | | |"
    after = "" if h.moving else " (hardly moves: no band)"
    return (f"| {h.r2_distance:.2f} | {h.r2_heading:.2f} | {h.r2_field:.2f} | {h.r2_both:.2f} "
            f"| {h.heading_std_db:.1f} | {h.lag_s:+.0f} -> {h.lag_after_s:+.0f} "
            f"| {', '.join(h.outside()) or 'none'}{after} |")


HEADING_HEAD = ("| session | R² distance | + heading | + x,y field | + both | heading term dB "
                "| RSSI lag s -> without heading | outside the moving-session bands |")


def heading_table(real: list[SessionStats], groups: list[tuple[str, list[tuple[int, int,
                  SessionStats]]]]) -> str:
    """Markdown: the issue's real figures, any real session with heading, and every
    simulated session's heading statistics with a count of those inside the bands."""
    lines = [HEADING_HEAD, "|" + "---|" * 8]
    for name, *v in REAL_FIGURES:
        lag = "—" if not np.isfinite(v[5]) else f"{v[5]:+.0f} -> {v[6]:+.0f}"
        lines.append(f"| real {name} (issue 22, raw log) | {v[0]:.2f} | {v[1]:.2f} | "
                     f"{v[2]:.2f} | {v[3]:.2f} | {v[4]:.1f} | {lag} | |")
    for s in real:
        if s.heading is not None:
            lines.append(f"| real {s.name} (imported here) " + _heading_cells(s.heading))
    summary = []
    for label, rows in groups:
        inside = 0
        for day, seed, stats in rows:
            lines.append(f"| {label} day {day} seed {seed} " + _heading_cells(stats.heading))
            inside += int(stats.heading is not None and not stats.heading.outside())
        summary.append(f"{label}: {inside}/{len(rows)} inside")
    bands = ", ".join(f"{k} [{lo:g}, {hi:g}]" for k, (lo, hi) in BANDS.items())
    return "\n".join(lines + ["", f"Moving-session bands ({bands}): " + "; ".join(summary)
                              + "."])


def sweep_table(rows: list[tuple[int, int, SessionStats]],
                limits: dict[tuple[str, str], tuple[float, float]], minutes: float) -> str:
    """Markdown: one row per simulated session, its target-link figures and what is outside."""
    lines = ["| day | seed | corr(d, -dBm) | exponent | half-life s | range m | RSSI lag s | "
             "target std | target changes | target lag1 | outside the real range |",
             "|" + "---|" * 11]
    per_stat: dict[tuple[str, str], list[int]] = {}
    failing = []
    for day, seed, stats in rows:
        checks = check_stats(stats, limits)
        for c in checks:
            hit = per_stat.setdefault((c.role, c.stat), [0, 0])
            hit[0] += int(c.ok)
            hit[1] += 1
        bad = [c for c in checks if not c.ok]
        if any(c.stat in ACCEPTANCE for c in bad):
            failing.append(f"day {day} seed {seed}")
        k = stats.link
        assert k is not None, "a simulated session always has its target link"
        target = next(n for n in stats.nodes if n.node_id == k.node_id)
        outside = ", ".join(f"{'node ' + str(c.node_id) + ' ' if c.role != 'target' else ''}"
                            f"{c.stat} {_fmt(c.value)}" for c in bad) or "none"
        lines.append(f"| {day} | {seed} | {k.link_corr:.3f} | {k.exponent:.2f} | "
                     f"{k.half_life_s:.1f} | {k.distance_lo_m:.2f}-{k.distance_hi_m:.2f} | "
                     f"{k.peak_lag_s:+.0f} | {target.std_db:.2f} | {target.change_fraction:.3f} | "
                     f"{target.lag1_autocorr:.3f} | {outside} |")
    lines += ["", "| role | statistic | sessions inside |", "|---|---|---|"]
    for (role, stat), (ok, n) in sorted(per_stat.items()):
        lines.append(f"| {role} | {stat} | {ok}/{n} |")
    lines.append("")
    n = len(rows)
    lags = np.array([stats.link.peak_lag_s for _, _, stats in rows if stats.link is not None])
    if np.isfinite(lags).any():
        lines.append(f"The target's RSSI correlates best with the camera distance "
                     f"{int((lags < 0).sum())} times ahead of it, {int((lags > 0).sum())} "
                     f"times behind it and {int((lags == 0).sum())} times in step (lags "
                     f"{np.nanmin(lags):+.0f} to {np.nanmax(lags):+.0f} s; RSSI lag s, > 0 "
                     f"behind; the mount is drawn from the session seed, as the path is, "
                     f"so the {len(set(seed for _, seed, _ in rows))} seeds are the draws).")
        lines.append("")
    lines.append(f"({n} sessions of {minutes:g} min, resampled to {CALIBRATION_INTERVAL_S} s; "
                 "reference counts are per node, 4 per session.)")
    if failing:
        lines.append(f"OUTSIDE the acceptance (target link correlation or exponent): "
                     f"{', '.join(failing)}.")
    else:
        lines.append(f"Every one of the {n} sessions has the target link's correlation and "
                     f"exponent inside issue 12's acceptance bands.")
    return "\n".join(lines)


# Days 0-3 are the testbed's own layouts; the default scenario's later days are extra
# furniture layouts for training the shipped model. The sweep covers all of them.
CALIBRATED_DAYS = 4
SWEEP_SEEDS = 5
LEAD_LAG_SEEDS = 4  # sessions of one layout: each its own mount, so its own lead or lag


def calibrated_days(scenario: Scenario) -> range:
    return range(min(CALIBRATED_DAYS, len(scenario.days)))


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


def plot_lead_lag(real: list[Session], sims: list[Session], path: Path) -> None:
    """corr(distance(t), path loss(t + lag)) against the lag, the real 0.12 s sessions
    beside simulated ones: where each peaks is its `peak_lag_s`."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for s, style in [(s, "-") for s in real] + [(s, ":") for s in sims]:
        t = resample(s.ticks, CALIBRATION_INTERVAL_S) if s.meta.source == "sim" else s.ticks
        # The sorted files' rows are spaced at their mean step: group them by the nominal.
        nominal = s.meta.tick_s if s.meta.approximate_times else row_interval_s(t)
        if abs(nominal - CALIBRATION_INTERVAL_S) > 0.01:
            continue  # pos1's 1 s rows and slow robot: no lag to speak of
        target = session_target(s, t)
        if target is None:
            continue
        lags, corr = link_lag_curve(t, target)
        ax.plot(lags, corr, style, lw=1.5 if style == "-" else 1.0, label=s.name)
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("lag (s): > 0, the target's RSSI runs behind the camera")
    ax.set_ylabel("corr(distance, -dBm later)")
    ax.set_title("Lead or lag of the target's RSSI against the camera distance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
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


def _raw_sessions(real_dir: Path, root: Path) -> list[Path]:
    """Every raw log among real_dir's CSV files imported (their runs), for their heading."""
    out: list[Path] = []
    for f in sorted(real_dir.glob("*.csv")):
        result = import_any(f, root / "raw" / f.stem)
        if isinstance(result, RawImport):
            out += [directory for directory, _, _ in result.sessions]
    return out


def build_report(real_dir: Path, img_dir: Path, minutes: float, seeds: int = SWEEP_SEEDS,
                 progress: bool = True) -> str:
    img_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        real = [load_session(import_sankhe2019(real_dir / f, root / f[:-4])) for f in REAL_FILES]
        heading_real = [session_stats(load_session(p)) for p in _raw_sessions(real_dir, root)]
        sims = [load_session(write_sim_session(
                    simulate(scenario, day, minutes, seed=0, name=f"sim day {day}"),
                    root / f"sim{day}")) for day in calibrated_days(scenario)]
        real_stats = [session_stats(s) for s in real]
        limits = bands(real_stats)
        rows = sweep_rows(scenario, range(len(scenario.days)), range(seeds), minutes, progress)
        report = ("### Real sessions\n\n" + real_table(real_stats)
                  + "\n\n### Bands\n\n" + bands_table(limits)
                  + f"\n\n### Every default session: days 0-{len(scenario.days) - 1} x seeds "
                  f"0-{seeds - 1}\n\n" + sweep_table(rows, limits, minutes)
                  + "\n\n### Heading (issue 22), real beside simulated\n\n"
                  + heading_table(heading_real, [("default", rows),
                                                 ("training", training_rows(scenario,
                                                                            progress))]))
        plot_rssi_vs_distance(real, sims, img_dir / "sim_rssi_vs_distance.png")
        plot_shadowing_days(scenario, img_dir / "sim_shadowing_days.png")
        plot_traces(real[1], sims[0], img_dir / "sim_traces.png")
        mounts = [Session(Path("."), r.meta, r.ticks) for r in (
            simulate(scenario, 0, minutes, seed=k, name=f"sim day 0 seed {k}")
            for k in range(LEAD_LAG_SEEDS))]
        plot_lead_lag(real, mounts, img_dir / "sim_lead_lag.png")
    return report

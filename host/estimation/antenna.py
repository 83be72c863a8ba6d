"""The target link's heading term: g(heading), a per-mount pattern of a few harmonics.

The target's RSSI is modelled as

    RSSI = level − 10 n log10 d + g(heading) + noise,
    g(θ) = Σ_k a_k cos kθ + b_k sin kθ   (k = 1..order; no constant: the level holds it)

where heading is the robot's, in degrees, in whatever frame its source gives (the
camera's, a gyro's up to an offset, odometry's): the pattern is learned in that frame.
The board's antenna, the robot's body and how the board is mounted make g; it differs
after every remount, so it is estimated per session.

Two ways to get it:
- `fit_pattern`: least squares on a stretch where the rest of the model is known (a
  spin in place, where d is constant; a camera-labelled stretch, where d is measured).
  It returns the pattern and how well it fits.
- `OnlinePattern`: label-free, as the session runs, from a flat start: a Bayesian
  linear regression of the target's RSSI on [1, the harmonics] with exponential
  forgetting, so the intercept follows the level and the session's slow drift while
  the harmonics accumulate what turning the robot reveals. The distance term is left
  in the residual: over whole lanes the robot is as often near as far in each heading,
  so it averages out, but it is slow and large, which is why each reading counts only
  as a fraction of an independent sample (`decorrelation_s`).

How settled a pattern is: the standard deviation of its peak-to-peak, from the
coefficients' covariance by linearisation (the gradient of g(θmax) − g(θmin)).
`settled` is true when twice that is within SETTLED_P2P_DB, the tolerance the
evaluation checks the fitted peak-to-peak against the true one with.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from host.core.errors import InputError

DEFAULT_ORDER = 2
# The prior on each harmonic coefficient (dB): a flat start that lets a pattern of the
# size measured on the authors' sessions (3.0–3.7 dB std) be learned quickly.
PRIOR_COEFFICIENT_DB = 4.0
# The intercept's prior: any level.
PRIOR_LEVEL_DB = 100.0
# Twice the peak-to-peak's std within this: settled.
SETTLED_P2P_DB = 2.0
DEFAULT_MEMORY_S = 900.0
DEFAULT_DECORRELATION_S = 5.0
# > 0: both the RSSI and the harmonics minus their own running means over about this
# long (the distance term and the level change slowly, a turn changes g at once). Off by
# default: on the tuning sessions (host.evaluate.heading, seeds 900+) 30 s and 60 s
# left peak-to-peak errors up to 8.6–11.3 dB after the first five minutes against
# 4.9–6.2 dB without, and their stated sd covered the error less often (|z| < 2 on
# 81–87 % of the time against 92–94 %).
DEFAULT_HIGHPASS_S = 0.0
DEFAULT_REFRESH_S = 1.0
# Angles the peak-to-peak is searched over, and the sectors an online pattern marks visited.
_GRID_DEG = np.arange(0.0, 360.0, 2.0)
SECTOR_DEG = 10.0
# A sector counts as visited after this many seconds of readings in it: a heading seen
# for a moment has too few readings to say what g is there.
MIN_SECTOR_S = 20.0


class AntennaError(ValueError):
    """A pattern that cannot be used (wrong shape, not finite)."""


# What an antenna file (`host.collect spin`'s antenna.json) says it is.
ANTENNA_FORMAT = "wifi-distance antenna pattern"
ANTENNA_FILE = "antenna.json"


def harmonics(heading_deg: np.ndarray | float, order: int = DEFAULT_ORDER) -> np.ndarray:
    """(N, 2·order) design matrix [cos θ, sin θ, cos 2θ, sin 2θ, ...]."""
    theta = np.radians(np.atleast_1d(np.asarray(heading_deg, dtype=np.float64)))
    k = np.arange(1, order + 1)
    angles = theta[:, None] * k[None, :]
    out = np.empty((len(theta), 2 * order))
    out[:, 0::2], out[:, 1::2] = np.cos(angles), np.sin(angles)
    return out


def _harmonic_row(heading_deg: float, order: int) -> list[float]:
    """One heading's [cos θ, sin θ, cos 2θ, ...] in plain floats (the live path calls
    this per reading; numpy's per-call overhead is most of the cost for five values)."""
    theta = math.radians(heading_deg)
    row = []
    for k in range(1, order + 1):
        row += [math.cos(k * theta), math.sin(k * theta)]
    return row


@dataclass(frozen=True)
class HeadingPattern:
    """g(θ) by its harmonic coefficients, with their covariance (dB²)."""

    coefficients: np.ndarray  # (2·order,) a1, b1, a2, b2, ...
    covariance: np.ndarray  # (2·order, 2·order)
    # The headings (°) the pattern was learned on, where its peak-to-peak is read; None:
    # the whole circle. Elsewhere g is the flat prior's extrapolation, which says little.
    support_deg: np.ndarray | None = None

    @classmethod
    def flat(cls, order: int = DEFAULT_ORDER) -> HeadingPattern:
        return cls(np.zeros(2 * order), np.eye(2 * order) * PRIOR_COEFFICIENT_DB ** 2)

    @property
    def order(self) -> int:
        return len(self.coefficients) // 2

    def gain_db(self, heading_deg: np.ndarray | float) -> np.ndarray:
        """g at each heading (NaN heading: NaN)."""
        return harmonics(heading_deg, self.order) @ self.coefficients

    def gain_at(self, heading_deg: float) -> float:
        """g at one heading, as a float."""
        return float(sum(c * h for c, h in zip(self.coefficients.tolist(),
                                                _harmonic_row(heading_deg, self.order),
                                                strict=True)))

    def _extremes(self) -> tuple[float, float]:
        grid = _GRID_DEG if self.support_deg is None or not len(self.support_deg) \
            else np.asarray(self.support_deg, dtype=np.float64)
        g = self.gain_db(grid)
        return float(grid[int(np.argmax(g))]), float(grid[int(np.argmin(g))])

    def peak_to_peak_db(self) -> float:
        hi, lo = self._extremes()
        return float(self.gain_db(hi)[0] - self.gain_db(lo)[0])

    def peak_to_peak_sd_db(self) -> float:
        """The peak-to-peak's standard deviation (linearised at the current extremes)."""
        hi, lo = self._extremes()
        if hi == lo:  # flat: no extremes to linearise at; the widest pointwise spread
            x = harmonics(_GRID_DEG, self.order)
            pointwise = np.einsum("ij,jk,ik->i", x, self.covariance, x)
            return float(math.sqrt(2.0 * max(float(pointwise.max()), 0.0)))
        grad = (harmonics(hi, self.order) - harmonics(lo, self.order))[0]
        return float(math.sqrt(max(grad @ self.covariance @ grad, 0.0)))

    def std_db(self) -> float:
        """The pattern's std over all headings (each harmonic's amplitude / √2)."""
        return float(math.sqrt(np.sum(self.coefficients ** 2) / 2.0))

    @property
    def settled(self) -> bool:
        """Twice the peak-to-peak's sd within SETTLED_P2P_DB, over headings seen enough."""
        if self.support_deg is not None and len(self.support_deg) < 2:
            return False
        return 2.0 * self.peak_to_peak_sd_db() <= SETTLED_P2P_DB

    def to_dict(self) -> dict[str, object]:
        return {"order": self.order, "coefficients_db": [float(c) for c in self.coefficients],
                "covariance_db2": [[float(v) for v in row] for row in self.covariance],
                "peak_to_peak_db": self.peak_to_peak_db(),
                "peak_to_peak_sd_db": self.peak_to_peak_sd_db(), "settled": self.settled}

    @classmethod
    def from_dict(cls, raw: dict[str, object]) -> HeadingPattern:
        """The inverse of to_dict; AntennaError on anything malformed."""
        try:
            coefficients = np.asarray(raw["coefficients_db"], dtype=np.float64)
            covariance = np.asarray(raw.get("covariance_db2", np.zeros(
                (len(coefficients), len(coefficients)))), dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            raise AntennaError("an antenna pattern needs 'coefficients_db', a list of "
                               "numbers (and optionally 'covariance_db2')") from None
        n = len(coefficients)
        if coefficients.ndim != 1 or n == 0 or n % 2:
            raise AntennaError(f"'coefficients_db' needs an even number of values (cos, sin "
                               f"per harmonic), got {n}")
        if covariance.shape != (n, n):
            raise AntennaError(f"'covariance_db2' must be {n}x{n}, got {covariance.shape}")
        if not (np.isfinite(coefficients).all() and np.isfinite(covariance).all()):
            raise AntennaError("the antenna pattern holds a value that is not finite")
        return cls(coefficients, covariance)


@dataclass(frozen=True)
class PatternFit:
    """A least-squares pattern and how well it fits the stretch it was fitted on."""

    pattern: HeadingPattern
    level_db: float  # the intercept
    r2: float  # share of the residual's variance the pattern explains
    rms_db: float  # what is left
    n: int
    heading_span_deg: float  # the widest gap between visited headings, subtracted from 360
    exponent: float = float("nan")  # the path-loss n, where the distance was fitted too

    def to_dict(self) -> dict[str, object]:
        return {**self.pattern.to_dict(), "level_db": self.level_db, "r2": self.r2,
                "rms_db": self.rms_db, "n": self.n, "heading_span_deg": self.heading_span_deg,
                "path_loss_exponent": self.exponent if math.isfinite(self.exponent) else None}


def heading_span_deg(heading_deg: np.ndarray) -> float:
    """How much of the circle the headings cover: 360 minus the widest empty gap."""
    h = np.sort(np.mod(np.asarray(heading_deg, dtype=np.float64)[
        np.isfinite(heading_deg)], 360.0))
    if len(h) < 2:
        return 0.0
    gaps = np.diff(np.concatenate([h, [h[0] + 360.0]]))
    return float(360.0 - gaps.max())


def fit_pattern(heading_deg: np.ndarray, residual_db: np.ndarray, order: int = DEFAULT_ORDER,
                effective_fraction: float = 1.0,
                distance_m: np.ndarray | None = None) -> PatternFit:
    """Least squares of `residual_db` (for a spin in place, the RSSI itself) on
    [1, harmonics], and on log10 d too where `distance_m` is given (a camera-labelled
    stretch: the path-loss law fitted with the pattern); rows with a NaN are skipped.
    `effective_fraction` scales the sample count the covariance believes (correlated
    readings). AntennaError when too few rows remain."""
    h, y = np.asarray(heading_deg, float), np.asarray(residual_db, float)
    d = None if distance_m is None else np.asarray(distance_m, float)
    ok = np.isfinite(h) & np.isfinite(y)
    if d is not None:
        ok &= np.isfinite(d) & (d > 0)
    h, y = h[ok], y[ok]
    x = np.column_stack([np.ones(len(h)), harmonics(h, order)])
    if d is not None:
        x = np.column_stack([x, np.log10(d[ok])])
    if len(h) < 2 * x.shape[1]:
        raise AntennaError(f"{len(h)} rows with a heading and an RSSI: too few to fit "
                           f"{2 * order} harmonic coefficients")
    prior = np.diag([PRIOR_LEVEL_DB ** -2] + [PRIOR_COEFFICIENT_DB ** -2] * (2 * order)
                    + ([PRIOR_LEVEL_DB ** -2] if d is not None else []))
    gram = x.T @ x
    beta = np.linalg.solve(gram + prior * 1e-6, x.T @ y)
    resid = y - x @ beta
    dof = max(len(y) - x.shape[1], 1)
    sigma2 = float(resid @ resid / dof)
    n_eff = max(len(y) * effective_fraction, 1.0)
    cov = np.linalg.inv(gram * (n_eff / len(y)) / max(sigma2, 1e-9) + prior)
    total = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / total if total > 0 else 0.0
    k = 1 + 2 * order
    return PatternFit(HeadingPattern(beta[1:k], cov[1:k, 1:k]), float(beta[0]), r2,
                      math.sqrt(sigma2), int(len(y)), heading_span_deg(h),
                      -float(beta[k]) / 10 if d is not None else float("nan"))


@dataclass
class OnlinePattern:
    """Label-free, causal estimate of g from the target's RSSI and the heading (module
    note): `update` per reading, `pattern` when needed."""

    order: int = DEFAULT_ORDER
    memory_s: float = DEFAULT_MEMORY_S
    decorrelation_s: float = DEFAULT_DECORRELATION_S
    highpass_s: float = DEFAULT_HIGHPASS_S
    # The fit is solved again at most this often (reading time): a pattern a second old
    # corrects as well, and solving at every reading of every target costs ~0.4 ms each.
    refresh_s: float = DEFAULT_REFRESH_S
    _info: np.ndarray = field(init=False, repr=False)
    _vector: np.ndarray = field(init=False, repr=False)
    _noise: float = field(init=False, default=float("nan"))
    _last_t: float = field(init=False, default=float("nan"))
    _cache: HeadingPattern | None = field(init=False, default=None, repr=False)
    _beta: np.ndarray | None = field(init=False, default=None, repr=False)
    _solved_t: float = field(init=False, default=-math.inf, repr=False)
    n: int = field(init=False, default=0)
    _mean_x: np.ndarray | None = field(init=False, default=None, repr=False)
    _mean_y: float = field(init=False, default=0.0, repr=False)
    _sector_s: np.ndarray = field(init=False, repr=False,
                                  default_factory=lambda: np.zeros(int(360 / SECTOR_DEG)))
    _sector_xy: np.ndarray = field(init=False, repr=False,
                                   default_factory=lambda: np.zeros((int(360 / SECTOR_DEG), 2)))

    def __post_init__(self) -> None:
        p = 2 * self.order + 1
        self._info = np.zeros((p, p))
        self._vector = np.zeros(p)
        self._prior = np.diag([PRIOR_LEVEL_DB ** -2] + [PRIOR_COEFFICIENT_DB ** -2]
                              * (2 * self.order))

    def update(self, t_s: float, heading_deg: float, rssi_dbm: float) -> None:
        """One reading of the target at t_s with the heading then."""
        if not (math.isfinite(heading_deg) and math.isfinite(rssi_dbm)):
            return
        dt = t_s - self._last_t if math.isfinite(self._last_t) else 0.0
        dt = min(max(dt, 0.0), 60.0)
        self._last_t = t_s
        if dt > 0:
            decay = math.exp(-dt / self.memory_s)
            self._info *= decay
            self._vector *= decay
        x = np.array([1.0, *_harmonic_row(heading_deg, self.order)])
        y = rssi_dbm
        if self.highpass_s > 0:
            if self._mean_x is None:
                self._mean_x, self._mean_y = x.copy(), y
            else:
                a = 1.0 - math.exp(-dt / self.highpass_s)
                self._mean_x = self._mean_x + a * (x - self._mean_x)
                self._mean_y += a * (y - self._mean_y)
            x = x - self._mean_x
            x[0] = 1.0
            y = y - self._mean_y
        # The residual against the current fit, for the noise level the covariance uses.
        if self.n >= 2 * len(x) and self._beta is not None:
            r2 = (y - x @ self._beta) ** 2
            self._noise = r2 if not math.isfinite(self._noise) else \
                self._noise + min(dt / 60.0, 1.0) * (r2 - self._noise)
        weight = min(dt / self.decorrelation_s, 1.0) if dt > 0 else 1.0 / 20
        self._info += weight * np.outer(x, x)
        self._vector += weight * x * y
        self.n += 1
        sector = int(np.mod(heading_deg, 360.0) // SECTOR_DEG) % len(self._sector_s)
        self._sector_s[sector] += dt
        # Each sector's mean heading, where its g is read (a sector's centre may lie off
        # the headings driven, where unseen harmonics extrapolate).
        theta = math.radians(heading_deg)
        self._sector_xy[sector] += max(dt, 1e-3) * np.array([math.cos(theta), math.sin(theta)])
        if t_s - self._solved_t >= self.refresh_s:
            self._solve(t_s)

    def _solve(self, t_s: float) -> None:
        """The fit now: the data's information plus a weak prior (so that unseen
        directions stay flat)."""
        noise = self._noise if math.isfinite(self._noise) else 9.0
        a = self._info / noise + self._prior
        cov = np.linalg.inv(a)
        self._beta = cov @ (self._vector / noise)
        seen = self._sector_s >= MIN_SECTOR_S
        support = np.degrees(np.arctan2(self._sector_xy[seen, 1], self._sector_xy[seen, 0]))
        self._cache = HeadingPattern(self._beta[1:], cov[1:, 1:], support)
        self._solved_t = t_s

    def pattern(self) -> HeadingPattern:
        """The fit as of its last solve (at most `refresh_s` old; flat before any
        reading)."""
        if self._cache is None:
            self._cache = HeadingPattern.flat(self.order)
        return self._cache

    def correct(self, heading_deg: float, rssi_dbm: float) -> float:
        """The reading with the heading term removed (unchanged without a heading)."""
        if not math.isfinite(heading_deg):
            return rssi_dbm
        return float(rssi_dbm - self.pattern().gain_at(heading_deg))


def write_antenna_file(path: Path | str, fit: PatternFit, **about: object) -> None:
    """An antenna file: the fitted pattern, how well it fits, and `about` (the target,
    the session, where the heading came from)."""
    Path(path).write_text(json.dumps({"format": ANTENNA_FORMAT, **about, **fit.to_dict()},
                                     indent=1) + "\n")


def read_antenna_file(path: Path | str) -> HeadingPattern:
    """The pattern in an antenna file; InputError naming the file when it is not one."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except OSError as exc:
        raise InputError(f"cannot read the antenna file ({exc.strerror or exc})", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not a JSON antenna file ({exc})", path) from None
    if not isinstance(raw, dict) or raw.get("format") != ANTENNA_FORMAT:
        raise InputError(f"not an antenna file (no \"format\": \"{ANTENNA_FORMAT}\"; "
                         "make one with `python -m host.collect spin`)", path)
    try:
        return HeadingPattern.from_dict(raw)
    except AntennaError as exc:
        raise InputError(str(exc), path) from None

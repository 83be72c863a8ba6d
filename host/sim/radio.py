"""What each node's WiFi.RSSI() returns over time: the physics and the ESP8266.

The continuous received power of a link (node ↔ WAP) is
    P(t) = P_1m + chip offset + day offset − 10 n log10 d − shadowing(p) − obstacles
           + Rician fading(p) − robot-body blockage(t) + temporal drift(t)
with p the node's position. The chip measures it on each beacon it hears
(102.4 ms apart, its own phase), rounds to an integer dBm and holds it until
the next beacon; now and then a beacon is missed (the value is held longer)
or the read fails (WiFi.RSSI() returns 31, the ESP8266's failure value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.sim.scenario import RadioParams
from host.sim.shadowing import ShadowingField

SPEED_OF_LIGHT = 299_792_458.0
RSSI_FAILURE = 31  # what the ESP8266's WiFi.RSSI() returns when it cannot read RSSI
_MIN_DISTANCE_M = 0.1  # the far-field model means nothing closer than this


def wavelength_m(frequency_ghz: float) -> float:
    return SPEED_OF_LIGHT / (frequency_ghz * 1e9)


@dataclass(frozen=True)
class FadingField:
    """Rician small-scale fading as a function of position (a sum of plane waves).

    A line-of-sight wave from the WAP plus `M` scattered waves from random
    directions; moving λ/2 ≈ 6 cm decorrelates the scattered part (Clarke's
    J0 correlation), and coming back to a place gives the same fade, as it
    does in a static room.
    """

    k_factor: float  # linear Rician K
    wavenumber: float  # 2π/λ, rad/m
    los_phase: float
    angles: np.ndarray  # (M,) arrival directions
    phases: np.ndarray  # (M,)

    def gain_db(self, xy: np.ndarray, wap: tuple[float, float]) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        d = np.hypot(xy[:, 0] - wap[0], xy[:, 1] - wap[1])
        los = np.sqrt(self.k_factor / (self.k_factor + 1.0)) * np.exp(
            1j * (self.los_phase - self.wavenumber * d))
        proj = xy[:, :1] * np.cos(self.angles) + xy[:, 1:] * np.sin(self.angles)
        scattered = np.exp(1j * (self.wavenumber * proj + self.phases)).sum(axis=1)
        scattered *= np.sqrt(1.0 / ((self.k_factor + 1.0) * len(self.angles)))
        return 20.0 * np.log10(np.maximum(np.abs(los + scattered), 1e-4))


def draw_fading(params: RadioParams, rng: np.random.Generator) -> FadingField:
    m = params.fading_paths
    return FadingField(
        k_factor=10.0 ** (params.rician_k_db / 10.0),
        wavenumber=2.0 * np.pi / wavelength_m(params.frequency_ghz),
        los_phase=float(rng.uniform(0, 2 * np.pi)),
        angles=rng.uniform(0, 2 * np.pi, m),
        phases=rng.uniform(0, 2 * np.pi, m),
    )


def smooth_process(t_s: np.ndarray, sigma: float, tau_s: float,
                   rng: np.random.Generator) -> np.ndarray:
    """A smooth stationary Gaussian process (Gaussian correlation, time scale tau_s) at t_s.

    Smooth on purpose: a rough process (random walk, Ornstein-Uhlenbeck) near
    an integer boundary would flip the rounded RSSI on every beacon, which the
    real reference nodes do not do.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    if sigma <= 0 or len(t_s) == 0:
        return np.zeros(len(t_s))
    step = tau_s / 6.0
    half = int(np.ceil(4 * tau_s / step))
    n = int(np.ceil((t_s.max() - t_s.min()) / step)) + 2
    kernel = np.exp(-0.5 * (np.arange(-half, half + 1) * step / tau_s) ** 2)
    noise = rng.standard_normal(n + 2 * half)
    size = 1 << int(np.ceil(np.log2(len(noise) + len(kernel))))
    conv = np.fft.irfft(np.fft.rfft(noise, size) * np.fft.rfft(kernel, size), size)
    grid = conv[2 * half: 2 * half + n] * (sigma / np.sqrt(np.sum(kernel**2)))
    return np.interp(t_s, t_s.min() + np.arange(n) * step, grid)


def body_block_loss(node_xy: tuple[float, float], wap: tuple[float, float],
                    robots_xy: np.ndarray, robot_radius_m: float, loss_db: float,
                    wavelength: float) -> np.ndarray:
    """Extra loss on a fixed link while robot bodies obstruct its first Fresnel zone.

    robots_xy: (R, T, 2) positions of every robot at T times. Full loss while a
    body covers the line of sight, fading out quadratically as the clearance
    grows to the Fresnel radius at that point of the link.
    """
    a = np.asarray(node_xy, dtype=np.float64)
    b = np.asarray(wap, dtype=np.float64)
    ab = b - a
    length = float(np.hypot(*ab))
    u = np.clip(((robots_xy - a) @ ab) / (length**2), 0.0, 1.0)
    closest = a + u[..., None] * ab
    clearance = np.hypot(*(robots_xy - closest).transpose(2, 0, 1)) - robot_radius_m
    d1, d2 = u * length, (1.0 - u) * length
    fresnel = np.sqrt(np.maximum(wavelength * d1 * d2 / length, 1e-6))
    partial = np.clip(1.0 - clearance / fresnel, 0.0, 1.0) ** 2
    return (loss_db * partial).sum(axis=0)


@dataclass(frozen=True)
class AntennaPattern:
    """Azimuth gain of a node's antenna: a first and a second harmonic in the angle."""

    ripple_db: float
    phase1: float
    phase2: float
    weight2: float  # share of the ripple's power in the second harmonic

    def gain_db(self, angle_rad: np.ndarray) -> np.ndarray:
        # Each harmonic a cos has std a/sqrt(2); scale so the total std is ripple_db.
        a1 = self.ripple_db * np.sqrt(2.0 * (1.0 - self.weight2))
        a2 = self.ripple_db * np.sqrt(2.0 * self.weight2)
        return a1 * np.cos(angle_rad - self.phase1) + a2 * np.cos(2.0 * angle_rad - self.phase2)


def draw_antenna(ripple_db: float, second_share: float, rng: np.random.Generator
                 ) -> AntennaPattern:
    """The pattern's phases drawn; `second_share` of its power in the second harmonic."""
    return AntennaPattern(ripple_db, float(rng.uniform(0, 2 * np.pi)),
                          float(rng.uniform(0, 2 * np.pi)), second_share)


@dataclass(frozen=True)
class BeaconTrace:
    """One node's WiFi.RSSI() over time: the value it returns from t_s on."""

    t_s: np.ndarray  # (B,) times of the beacons the chip heard
    rssi: np.ndarray  # (B,) int16 dBm, or RSSI_FAILURE where the read failed


def beacon_times(duration_s: float, params: RadioParams, rng: np.random.Generator
                 ) -> np.ndarray:
    """Beacon instants at this node, with its own phase, the missed ones removed."""
    phase = rng.uniform(0.0, params.beacon_interval_s)
    t = phase + np.arange(int(np.ceil(duration_s / params.beacon_interval_s)) + 1) \
        * params.beacon_interval_s
    t = t[t < duration_s]
    heard = rng.random(len(t)) >= params.beacon_miss_prob
    return t[heard]


def disturbed(t_s: np.ndarray, rate_hz: float, mean_s: float,
              rng: np.random.Generator) -> np.ndarray:
    """Which instants fall inside episodes that start at rate_hz and last ~Exp(mean_s)."""
    t_s = np.asarray(t_s, dtype=np.float64)
    if rate_hz <= 0 or len(t_s) == 0:
        return np.zeros(len(t_s), dtype=bool)
    span = float(t_s.max()) + mean_s
    n = int(rate_hz * span * 2 + 10)
    starts = np.cumsum(rng.exponential(1.0 / rate_hz, n)) - mean_s
    ends = starts + rng.exponential(mean_s, n)
    # Episodes may overlap: the latest end among those already started decides.
    reach = np.maximum.accumulate(ends)
    last = np.searchsorted(starts, t_s, side="right") - 1
    return (last >= 0) & (t_s < reach[np.maximum(last, 0)])


def chip_readout(t_s: np.ndarray, power_dbm: np.ndarray, noise_sigma_db: float,
                 noisy: np.ndarray, noisy_sigma_db: float, failure_prob: float,
                 rng: np.random.Generator) -> BeaconTrace:
    """The integer value the chip holds after each heard beacon (31 where it failed).

    noisy marks the beacons inside disturbed episodes, which get extra noise.
    """
    sigma = np.where(noisy, np.hypot(noise_sigma_db, noisy_sigma_db), noise_sigma_db)
    measured = power_dbm + sigma * rng.standard_normal(len(power_dbm))
    rssi = np.clip(np.rint(measured), -120, -1).astype(np.int16)
    failed = rng.random(len(rssi)) < failure_prob
    rssi[failed] = RSSI_FAILURE
    return BeaconTrace(np.asarray(t_s, dtype=np.float64), rssi)


def link_power_dbm(xy: np.ndarray, wap: tuple[float, float], params: RadioParams,
                   offset_db: float, shadowing: ShadowingField, fading: FadingField
                   ) -> np.ndarray:
    """Static part of the received power at positions xy: path loss, shadowing, fading."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    d = np.maximum(np.hypot(xy[:, 0] - wap[0], xy[:, 1] - wap[1]), _MIN_DISTANCE_M)
    return (params.rssi_at_1m_dbm + offset_db - 10.0 * params.path_loss_exponent * np.log10(d)
            - shadowing.at(xy) + fading.gain_db(xy, wap))

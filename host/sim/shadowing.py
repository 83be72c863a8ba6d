"""Spatially correlated shadowing: a Gaussian random field over the room.

Shadowing (log-normal, in dB a Gaussian) is what furniture and walls do to a
link: it depends on where the node is, not when, and nearby positions see
nearly the same value. Gudmundson's model gives the correlation of two
positions Δ apart as exp(-|Δ| / d_corr). The field is drawn once per furniture
layout (day) on a grid by circulant embedding: white noise filtered in the
Fourier domain by the square root of the covariance's spectrum, on a torus
twice the room's size so the wrap-around does not correlate opposite walls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from host.sim.scenario import Obstacle, Rect

_OBSTACLE_SAMPLES = 24  # points along a link tested against obstacles


@dataclass(frozen=True)
class ShadowingField:
    """Shadowing in dB on a regular grid; bilinear lookup at arbitrary positions."""

    origin: tuple[float, float]  # (x, y) of grid[0, 0], metres
    step_m: float
    grid_db: np.ndarray  # (ny, nx)

    def at(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ny, nx = self.grid_db.shape
        fx = np.clip((xy[:, 0] - self.origin[0]) / self.step_m, 0, nx - 1.000001)
        fy = np.clip((xy[:, 1] - self.origin[1]) / self.step_m, 0, ny - 1.000001)
        ix, iy = fx.astype(np.int64), fy.astype(np.int64)
        wx, wy = fx - ix, fy - iy
        g = self.grid_db
        top = g[iy, ix] * (1 - wx) + g[iy, ix + 1] * wx
        bottom = g[iy + 1, ix] * (1 - wx) + g[iy + 1, ix + 1] * wx
        return top * (1 - wy) + bottom * wy


def gudmundson_field(room: Rect, sigma_db: float, decorrelation_m: float, step_m: float,
                     rng: np.random.Generator) -> ShadowingField:
    """A zero-mean field with std sigma_db and exponential spatial correlation."""
    nx = int(np.ceil(room.width / step_m)) + 2
    ny = int(np.ceil(room.depth / step_m)) + 2
    # Torus of twice the size: correlation at the far side is exp(-room/d), negligible.
    mx, my = 2 * nx, 2 * ny
    dx = np.minimum(np.arange(mx), mx - np.arange(mx)) * step_m
    dy = np.minimum(np.arange(my), my - np.arange(my)) * step_m
    cov = np.exp(-np.hypot(dx[None, :], dy[:, None]) / decorrelation_m)
    spectrum = np.maximum(np.fft.fft2(cov).real, 0.0)
    noise = rng.standard_normal((my, mx))
    field = np.fft.ifft2(np.sqrt(spectrum) * np.fft.fft2(noise)).real[:ny, :nx]
    # Normalise the realisation so every layout has the std the scenario asks for.
    field = (field - field.mean()) / field.std() * sigma_db
    return ShadowingField((room.x_min - step_m, room.y_min - step_m), step_m, field)


def obstacle_loss(a_xy: np.ndarray, b_xy: tuple[float, float],
                  obstacles: tuple[Obstacle, ...]) -> np.ndarray:
    """Extra loss (dB) of each link a→b from the obstacles it passes through."""
    a = np.asarray(a_xy, dtype=np.float64).reshape(-1, 2)
    loss = np.zeros(len(a))
    if not obstacles:
        return loss
    u = np.linspace(0.0, 1.0, _OBSTACLE_SAMPLES)[None, :]
    px = a[:, :1] + (b_xy[0] - a[:, :1]) * u
    py = a[:, 1:] + (b_xy[1] - a[:, 1:]) * u
    for ob in obstacles:
        r = ob.rect
        hit = ((px >= r.x_min) & (px <= r.x_max) & (py >= r.y_min) & (py <= r.y_max)).any(axis=1)
        loss += np.where(hit, ob.loss_db, 0.0)
    return loss

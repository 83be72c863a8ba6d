"""The physics gate of the live path: raw RSSI no room can show (every node at once
louder than RSSI_LOUD_DBM, a reference spread past RSSI_SPREAD_MAX_DB over a window, or
a reference moved more than REFERENCE_SHIFT_MAX_DB from the level it settled at) makes
a window `implausible` with its reason instead of an estimate (host.runtime.estimator)."""

from __future__ import annotations

import numpy as np

from host.core.defaults import REFERENCE_SETTLE_S
from host.core.limits import REFERENCE_SHIFT_MAX_DB, RSSI_LOUD_DBM, RSSI_SPREAD_MAX_DB


class PlausibleLevels:
    """The reference nodes' settled levels (their mean over the first REFERENCE_SETTLE_S
    of readings) and the rules a window's raw RSSI must pass."""

    def __init__(self, n_refs: int, settle_s: float = REFERENCE_SETTLE_S) -> None:
        self.settle_s = settle_s
        self._sum = np.zeros(n_refs)
        self._n = np.zeros(n_refs)
        self._first_t = np.full(n_refs, np.nan)

    def update(self, t_s: float, refs_dbm: np.ndarray) -> None:
        heard = np.isfinite(refs_dbm)
        self._first_t[heard & np.isnan(self._first_t)] = t_s
        settling = heard & (t_s - self._first_t <= self.settle_s)
        self._sum[settling] += refs_dbm[settling]
        self._n[settling] += 1

    def implausible(self, refs: np.ndarray, latest: np.ndarray, names: list[str]
                    ) -> str | None:
        """Why a window (refs: (W, R) raw dBm; latest: every column's last) cannot be,
        or None."""
        if len(latest) and np.all(latest >= RSSI_LOUD_DBM):
            return (f"every node at once at {np.min(latest):.0f} dBm or louder (no room has "
                    "each antenna centimetres away)")
        if not refs.shape[1]:
            return None
        spread = np.std(refs, axis=0)
        worst = int(np.argmax(spread))
        if spread[worst] > RSSI_SPREAD_MAX_DB:
            return (f"reference node {names[worst]}'s readings spread {spread[worst]:.0f} dB "
                    f"over the window (no radio at a fixed place varies past "
                    f"{RSSI_SPREAD_MAX_DB:g})")
        settled = self._n >= 20  # a level needs a second of readings at least
        if settled.any():
            level = self._sum[settled] / self._n[settled]
            shift = np.abs(refs[-1][settled] - level)
            k = int(np.argmax(shift))
            if shift[k] > REFERENCE_SHIFT_MAX_DB:
                name = np.asarray(names)[settled][k]
                return (f"reference node {name} at {refs[-1][settled][k]:.0f} dBm, "
                        f"{shift[k]:.0f} dB from its settled {level[k]:.0f} dBm")
        return None

"""What the room does to every link: the reference nodes' common-mode level.

The four reference nodes never move, so a change in their mean RSSI between sessions
is the room (people, doors, humidity, a re-seated access point, another radio's gain)
and not the robot: the paper's "changes in the environment". Pos1's target reads
about 13 dB below the 31-05 sessions', and so do its references; target minus the
references' mean differs by only a few dB between those sessions.

`reference_level` is that level: the mean over the reference columns and over the
first `settle_s` seconds of a session (RSSI only, no label). Subtracting it from every
column expresses all links relative to the room's level at the start of the session,
so a model trained in one session's level can read another's. Live, the level is the
running mean of the references since the start until `settle_s` has passed, then
frozen (host.runtime.estimator); offline the first `settle_s` seconds give it.
"""

from __future__ import annotations

import numpy as np

from host.core.defaults import REFERENCE_SETTLE_S


def reference_level(t_s: np.ndarray, rssi_dbm: np.ndarray, reference_columns: list[int],
                    settle_s: float = REFERENCE_SETTLE_S) -> float:
    """Mean RSSI (dBm) of the reference columns over the first settle_s seconds."""
    t = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(rssi_dbm, dtype=np.float64)[:, reference_columns]
    if len(t) == 0 or x.size == 0:
        return float("nan")
    early = t - t[0] <= settle_s
    with np.errstate(invalid="ignore"):
        values = x[early]
        values = values[np.isfinite(values)]
    if values.size == 0:
        values = x[np.isfinite(x)]
    return float(values.mean()) if values.size else float("nan")

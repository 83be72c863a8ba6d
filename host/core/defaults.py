"""Every host-wide default in one place, as firmware/include/defaults.h is for the boards.

A value here is what a tool, a model or the live path uses when nothing else says
otherwise (a flag, a recipe, a model's metadata); modules read it from here instead of
repeating the literal. Physical limits of the input (what RSSI can be) are not
defaults and live elsewhere.
"""

from __future__ import annotations

# The tick: the host samples every node's latest value on this grid, live and offline;
# the same 50 ms as the nodes' schedule (DEFAULT_SAMPLE_PERIOD_MS in defaults.h).
TICK_S = 0.05
NODE_SAMPLE_PERIOD_S = 0.05

# The network's input: the paper's window of 20 ticks of 5 nodes (4 references and the
# target), its output 30 distance bins over the training range.
WINDOW_TICKS = 20
N_NODES = 5
N_BINS = 30
# The default recipe's models (ctxridge, kernelfp, blend) read longer windows: running
# means up to 48 s of the authors' 0.12 s rows (docs/evaluation.md).
CONTEXT_WINDOW_TICKS = 400

# The references' level (host.estimation.references) is their mean over the first this
# many seconds of a session.
REFERENCE_SETTLE_S = 60.0

# Live: a node silent for longer than STALE_AFTER_S marks its estimate degraded; a value
# older than MAX_AGE_S gives no estimate at all.
STALE_AFTER_S = 0.5
MAX_AGE_S = 2.0
# How long host.infer waits for every node of a target to be heard before it says which
# are missing.
NODE_WAIT_S = 10.0

# Live: a target whose window is not full yet (the first seconds of a run, 48 s under
# the default recipe) gets an estimate once this many seconds of it hold every node,
# from what the window holds, marked warming up.
WARM_UP_S = 1.0
# ... and its stated interval grows by this much on each side times (1 - share of the
# window held)^2: the filter's weaker evidence alone left the first quarter of a 48 s
# window overconfident (python -m host.bench warmup; docs/integration.md).
WARM_UP_WIDEN_M = 1.0

# The stated interval: the central share of the estimate's distribution.
INTERVAL = 0.8

# A target's heading (host.link.heading_input) older than this is not used: a robot's
# odometry or the board's gyro reports at 10-20 Hz, so a second without one is a lost feed.
HEADING_MAX_AGE_S = 1.0

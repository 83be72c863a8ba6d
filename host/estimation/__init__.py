"""Estimation: what turns ticks into the network's input and its output into a tracked
estimate, the same code offline (host.learning) and live (host.runtime).

- `tracker`: the forward filter over the distance bins.
- `model_input`: held rows, running means and zeroed columns of the network's input.
- `references`: the reference nodes' common-mode level (the room's offset).
- `lag`: the lag at which one series correlates best with another.
- `antenna`: the target link's heading term g(heading): fitted, or learned label-free.
- `heading_term`: one target's heading input and the correction it gives its RSSI.

Pure numpy on top of host.core; it sits below learning and runtime, which may not
import each other, so that both share one implementation.
"""

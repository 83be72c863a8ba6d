"""Estimation: what turns ticks into the network's input and its output into a tracked
estimate, the same code offline (host.learning) and live (host.runtime).

- `tracker`: the forward filter over the distance bins.
- `model_input`: the network's input (`ModelInput`): column order, held rows, running
  centre, the references' level and zeroed columns, in a batch and a streaming form.
- `references`: the reference nodes' common-mode level (the room's offset).
- `lag`: the lag at which one series correlates best with another.
- `antenna`: the target link's heading term g(heading): fitted, or learned label-free.
- `heading_term`: one target's heading input and the correction it gives its RSSI.
- `direction`: a direction-aware forward filter, for a target whose heading nobody reports.
- `boards`: several boards on one robot, facing different ways, fused as one target.

Pure numpy on top of host.core; it sits below learning and runtime, which may not
import each other, so that both share one implementation.
"""

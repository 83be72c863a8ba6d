"""A calibrated simulator of the testbed: RSSI, robot motion, camera track and frames.

`python -m host.sim session` writes a session directory that every tool reads
like a recorded one; `host.sim.camera_render` renders ceiling-camera frames for
the tracker. See docs/simulator.md.
"""

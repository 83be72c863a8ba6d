"""The two node roles, named once for every layer (wire codec, sessions, models, sim).

A target rides on the robot and is the node whose distance is estimated; a reference
stands still at a known position. The strings are what session.json, the model's
metadata and the wire codec's role byte (host.link.protocol) spell.
"""

from __future__ import annotations

ROLE_TARGET = "target"
ROLE_REFERENCE = "reference"
ROLES = (ROLE_TARGET, ROLE_REFERENCE)

"""What the controller's parts read in one tick, once the packet is accepted and estimated."""

from __future__ import annotations

from typing import NamedTuple

from stepmpc.messages import VelocityCommand

from .estimator import EstimatedState
from .terrain import TerrainPlane


class Tick(NamedTuple):
    """One control tick's inputs: the packet's hardware `time` (s) and `dt` since the last used
    packet (s, 0 on the first), the gait frequency factor `k` of eq. (15), the estimated `state`,
    the velocity `command`, the heading reference `yaw_ref` (rad from world x, the commanded yaw
    rate integrated) and the estimated terrain `plane`. (A named tuple: immutable, and built once
    a tick at a fraction of a frozen dataclass's cost.)"""

    time: float
    dt: float
    k: float
    state: EstimatedState
    command: VelocityCommand
    yaw_ref: float
    plane: TerrainPlane

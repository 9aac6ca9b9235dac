"""The robot's nominal stance as the controller's parts plan with it: CoM height, step width and
where the line foot's support is centred. Units SI; heights above the ground, lengths in the sole
frame (x forward). And `matrix3`, the 3 x 3 matrices (rotations) the tick builds from floats."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stepmpc.config.robot import Foot
from stepmpc.model import SIDES, RobotModel

from .terrain import TerrainPlane


def matrix3(entries: tuple[float, ...]) -> np.ndarray:
    """The 3 x 3 matrix of nine Python floats in row order (built flat: numpy's nested-list
    discovery costs about as much again)."""
    return np.fromiter(entries, float, 9).reshape(3, 3)


@dataclass(frozen=True)
class StanceGeometry:
    """`com_height`: the CoM above the ground in the nominal stance (m); `step_width`: left sole
    minus right sole along y there (m); `support_centre`: the middle of the line foot, ahead of
    the sole point (m)."""

    com_height: float
    step_width: float
    support_centre: float

    @classmethod
    def of(cls, model: RobotModel, foot: Foot) -> StanceGeometry:
        nominal = model.nominal_configuration
        soles = {side: model.foot_placement(nominal, side).translation for side in SIDES}
        return cls(com_height=float(model.com(nominal)[2]), step_width=float(soles["left"][1] - soles["right"][1]),
                   support_centre=0.5 * (foot.toe_length - foot.heel_length))

    def com_height_over(self, plane: TerrainPlane, xy: np.ndarray) -> float:
        """CoM height reference (m, world) over world (x, y): the nominal height above `plane`."""
        return plane.height(xy[0], xy[1]) + self.com_height

"""The line-foot contact model shared by the task-space controller in Python (`stepmpc.runtime.tsc`)
and its CasADi formulation (`stepmpc.codegen.tsc_formulation`): the wrench cone of Ding et al. 2022,
eq. (12), (13), in the foot frame {F}, and which foot-frame rows a stance foot holds still.

A foot's wrench wF = [fx, fy, fz, mx, my, mz] is its force (N) and moment (N m) about the sole
point {F}, in the axes of {F}: x along the foot, z the sole's normal.
"""

from __future__ import annotations

import numpy as np

WRENCH = 6  # per foot: force (3) and moment (3)
CONTACT_ROWS = (0, 1, 2, 4, 5)  # foot-frame rows of a line contact: no roll (Ding et al. 2022, sec. II-D)
CONE_ROWS = 12


def line_foot_cone(friction: float, toe_length: float, heel_length: float, cop_margin: float = 0.0) -> np.ndarray:
    """The 12 x 6 matrix C of the line-foot contact wrench cone in the foot frame {F} (Ding et al.
    2022, eq. (12), (13)), for wF = [fx, fy, fz, mx, my, mz]: row 0 is fz (bounded by
    [fz_min, fz_max]), row 5 is mx (= 0), every other row reads C_i wF <= 0 (see `cone_bounds`).
    `cop_margin` (m) moves the toe and heel points of eq. (12)-(13) that far toward the ankle, so the
    centre of pressure stays inside the sole (0: the paper's cone); ValueError unless it is below
    both lengths."""
    if not 0.0 <= cop_margin < min(toe_length, heel_length):
        raise ValueError(f"cop_margin {cop_margin} m must be >= 0 and below the toe and heel lengths "
                         f"({toe_length} m, {heel_length} m)")
    mu, lt, lh = friction, toe_length - cop_margin, heel_length - cop_margin
    c = np.zeros((CONE_ROWS, WRENCH))
    c[0] = [0, 0, 1, 0, 0, 0]
    c[1] = [1, 0, -mu, 0, 0, 0]  # fx <= mu fz
    c[2] = [-1, 0, -mu, 0, 0, 0]  # -fx <= mu fz
    c[3] = [0, 1, -mu, 0, 0, 0]
    c[4] = [0, -1, -mu, 0, 0, 0]
    c[5] = [0, 0, 0, 1, 0, 0]  # m_x = 0: a line carries no roll moment
    c[6] = [0, 0, -lh, 0, 1, 0]  # m_y <= fz l_h
    c[7] = [0, 0, -lt, 0, -1, 0]  # -m_y <= fz l_t
    # Eq. (13) split into heel and toe forces: F_y^h = (l_t fy - mz)/L, F_z^h = (my + l_t fz)/L,
    # F_y^t = (mz + l_h fy)/L, F_z^t = (l_h fz - my)/L (L = l_h + l_t); |F_y^h| <= mu F_z^h and
    # |F_y^t| <= mu F_z^t are four linear bounds on m_z.
    c[8] = [0, lt, -mu * lt, 0, -mu, -1]
    c[9] = [0, -lt, -mu * lt, 0, -mu, 1]
    c[10] = [0, lh, -mu * lh, 0, mu, 1]
    c[11] = [0, -lh, -mu * lh, 0, mu, -1]
    return c


def cone_bounds(in_contact: bool, fz_min: float, fz_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the 12 cone rows; a foot not in contact gets fz = 0, which with
    the other rows forces its whole wrench to zero."""
    lower = np.full(CONE_ROWS, -np.inf)
    upper = np.zeros(CONE_ROWS)
    lower[5] = 0.0
    lower[0], upper[0] = (fz_min, fz_max) if in_contact else (0.0, 0.0)
    return lower, upper

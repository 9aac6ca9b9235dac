"""Layout of the LMPC solver's parameter vector and solution vector (the C ABI's contract).

Shared by the code generator (which builds the CasADi functions on this layout) and the runtime
binding (which packs `LmpcParameters` into it); importable without casadi. Dimensions depend only
on the horizon N. Units SI, world frame x forward / y left / z up.

Parameter vector p, in this order (name: shape):
  x_t (15)        current state [p_c, Theta, p_c_dot, Theta_dot, c] (m, rad, m/s, rad/s, m)
  u_t (6)         current wrench [F (N, world), m (N m, world, about c)]: the linearisation input
  x_ref (N, 15)   reference states for k = 1..N, row-major
  eta (N)         gait schedule, 1 where a step is taken at stage k = 0..N-1 (at most two ones)
  ts (1)          prediction step Ts, s
  plane_normal (3), plane_offset (1)   terrain plane A_P c = b_P (A_P = normal^T), eq. (9)
  nominal_steps (2, 3)   nominal world positions of the first and second new step, m
  foot_yaw (3)    yaw (rad, world) of the stance foot: now, after step 1, after step 2
  foot_lengths (2)  heel length l_h, toe length l_t (m) of the line foot, eq. (12)

Decision vector z = [x_1 .. x_N (N, 15), u_0 .. u_{N-1} (N, 6), delta_c_1 (3), delta_c_2 (3)] in
physical units; the QP's own variables are this z divided elementwise by STEPMPC_LMPC_Z_SCALE of the
generated dims header (input scaling and Ruiz equilibration, codegen/scaling.py). The C API's
solution getters return physical units.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

N_STATE = 15
N_INPUT = 6
N_STEP = 3


@dataclass(frozen=True)
class Block:
    name: str
    offset: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        size = 1
        for n in self.shape:
            size *= n
        return size

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


def _blocks(entries: list[tuple[str, tuple[int, ...]]]) -> dict[str, Block]:
    blocks, offset = {}, 0
    for name, shape in entries:
        blocks[name] = Block(name, offset, shape)
        offset += blocks[name].size
    return blocks


@lru_cache(maxsize=8)
def parameter_blocks(horizon: int) -> dict[str, Block]:
    """The parameter vector's blocks, in order, for horizon N (cached: do not mutate)."""
    return _blocks([
        ("x_t", (N_STATE,)), ("u_t", (N_INPUT,)), ("x_ref", (horizon, N_STATE)), ("eta", (horizon,)),
        ("ts", (1,)), ("plane_normal", (3,)), ("plane_offset", (1,)), ("nominal_steps", (2, N_STEP)),
        ("foot_yaw", (3,)), ("foot_lengths", (2,)),
    ])


@lru_cache(maxsize=8)
def decision_blocks(horizon: int) -> dict[str, Block]:
    """The QP decision vector's blocks, in order, for horizon N (cached: do not mutate)."""
    return _blocks([("x", (horizon, N_STATE)), ("u", (horizon, N_INPUT)),
                    ("delta_c_1", (N_STEP,)), ("delta_c_2", (N_STEP,))])


def size(blocks: dict[str, Block]) -> int:
    last = list(blocks.values())[-1]
    return last.offset + last.size

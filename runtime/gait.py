"""Gait schedule: standing (double support), and walking as single support alternating between
the feet with no double support and no aerial phase (Ding et al. 2022, sec. II-A).

Walking is a sequence of steps of duration stance_duration / K (K from the adaptive gait frequency,
eq. (15)); in each step one foot stands and the other swings. A swing ends when the foot touches
down late enough in the swing (from `early_touchdown_phase` on): its sole within `touchdown_height`
of the terrain the controller estimates, or blocked above its target (on uneven ground a crest
meets the foot before the estimated plane does: the foot stops, held above the target it is driven
to). On time this is the scheduled end; before it an early touchdown; and while the foot is still
in the air the swing goes on for up to `late_touchdown_time` (a late touchdown, in a trough: the
swing target keeps descending), after which it ends anyway. Standing starts walking when the
velocity command asks for motion or the capture point leaves the feet; walking comes to stand at a
touchdown when the command is zero and the CoM has slowed down. `eta` gives the LMPC its step
schedule. Times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stepmpc.config.gait import GaitConfig
from stepmpc.model import SIDES

STAND, WALK = "stand", "walk"


def other(side: str) -> str:
    return SIDES[1 - SIDES.index(side)]


@dataclass
class GaitPhase:
    """Where the gait is now: mode, the stance and swing feet (walking), time into the step (s),
    the step's scheduled duration (s) and the feet in contact."""

    mode: str
    stance: str | None
    swing: str | None
    elapsed: float
    duration: float
    contact: dict[str, bool]

    @property
    def remaining(self) -> float:
        """Time to the scheduled touchdown, s (0 when standing or late)."""
        return max(0.0, self.duration - self.elapsed) if self.mode == WALK else 0.0


# The feet in contact: standing, and walking on each stance foot (shared by the phases: read only).
_BOTH_FEET = {side: True for side in SIDES}
_SINGLE_SUPPORT = {stance: {stance: True, other(stance): False} for stance in SIDES}


class GaitScheduler:
    def __init__(self, cfg: GaitConfig):
        self.cfg = cfg
        self.mode = STAND
        self.stance: str | None = None
        self.elapsed = 0.0
        self.duration = cfg.stance_duration
        self.steps = 0

    def phase(self) -> GaitPhase:
        if self.mode == STAND:
            return GaitPhase(STAND, None, None, 0.0, self.duration, _BOTH_FEET)
        return GaitPhase(WALK, self.stance, other(self.stance), self.elapsed, self.duration,
                         _SINGLE_SUPPORT[self.stance])

    @property
    def contact(self) -> dict[str, bool]:
        """The feet in contact now (read only), as `phase().contact`."""
        return _BOTH_FEET if self.mode == STAND else _SINGLE_SUPPORT[self.stance]

    @property
    def swing(self) -> str | None:
        """The swing foot while walking, as `phase().swing`; None standing."""
        return None if self.mode == STAND else other(self.stance)

    def start_walking(self, first_swing: str, k: float, duration: float | None = None) -> None:
        """Lift `first_swing` now; the other foot stands. The step lasts stance_duration / k, or
        `duration` s (a step forced by a push: see `GaitSupervisor`)."""
        self.mode = WALK
        self.stance = other(first_swing)
        self.elapsed = 0.0
        self.duration = self.cfg.stance_duration / k if duration is None else duration
        self.steps = 0

    def advance(self, dt: float, k: float, swing_height: float, want_stop: bool, blocked: bool = False) -> bool:
        """Advance dt (s) while walking, K the gait frequency factor, `swing_height` the swing
        sole's height above the estimated terrain (m), `blocked` whether the swing foot is held
        up above its target (see module docstring). Returns True at a touchdown (the feet swap,
        or the robot comes to stand when `want_stop`)."""
        if self.mode != WALK:
            return False
        self.elapsed += dt
        cfg = self.cfg
        # Early touchdown: contact late in the swing ends it; late: past the schedule the swing
        # goes on (descending) until contact, or until late_touchdown_time has passed.
        landed = (self.elapsed >= cfg.early_touchdown_phase * self.duration
                  and (swing_height < cfg.touchdown_height or blocked))
        overdue = self.elapsed >= self.duration + cfg.late_touchdown_time
        if not (landed or overdue):
            return False
        self.steps += 1
        if want_stop:
            self.mode = STAND
            self.stance = None
        else:
            self.stance = other(self.stance)
        self.elapsed = 0.0
        self.duration = cfg.stance_duration / k
        return True

    def eta(self, n: int, ts: float) -> np.ndarray:
        """The LMPC's step schedule (Ding et al. 2022, eq. (8)) over n stages of ts s: eta_k = 1 if
        a touchdown falls in ((k - 1) ts, k ts] from now (a late touchdown, due now, is stage 0);
        later steps follow every stance_duration. At most two steps."""
        eta = np.zeros(n, dtype=int)
        if self.mode != WALK:
            return eta
        t_next = self.duration - self.elapsed
        steps = 0  # eta.sum(), counted
        while steps < 2:
            k = max(0, int(math.ceil(t_next / ts - 1e-9)))
            if k >= n:
                break
            steps += 1 - int(eta[k])  # a step already at stage k is not counted again
            eta[k] = 1
            t_next += self.duration
        return eta

"""The wave-field experiment's velocity tracking figure on analytic motions."""

import numpy as np
import pytest

from stepmpc.experiments.wavefield import stride_velocity_error

TICK = 0.002  # s


def motion(velocity, sway_amplitude=0.0, stride_s=0.8, heading=0.0, seconds=6.0):
    """A CoM moving at `velocity` (m/s) along `heading` with a sideways-and-back surge of one
    stride's period on top (m): what stride averaging must cancel."""
    time = np.arange(0.0, seconds, TICK)
    along = velocity * time + sway_amplitude * np.sin(2 * np.pi * time / stride_s)
    com = np.zeros((time.size, 3))
    com[:, 0], com[:, 1] = along * np.cos(heading), along * np.sin(heading)
    return time, com


@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_a_steady_walk_with_a_stride_periodic_surge_tracks_exactly(heading):
    time, com = motion(0.4, sway_amplitude=0.03, heading=heading)
    error = stride_velocity_error(time, com, np.full(time.size, 0.4), heading, 0.8, time > 1.0)
    # Within one tick's rounding of the stride window: 0.03 m * (2 pi / 0.8 s) * TICK / 0.8 s.
    assert error < 1e-3


def test_a_slow_walk_shows_its_velocity_deficit():
    time, com = motion(0.3)
    error = stride_velocity_error(time, com, np.full(time.size, 0.4), 0.0, 0.8, time > 1.0)
    assert error == pytest.approx(0.1, rel=1e-6)


def test_a_window_shorter_than_a_stride_has_no_figure():
    time, com = motion(0.4, seconds=0.5)
    assert stride_velocity_error(time, com, np.full(time.size, 0.4), 0.0, 0.8, time > 0.0) is None

"""The scenario terrain's true slope and amplitude, and the summary's comparison of the runtime's
slope estimates with it (stepmpc.config.scenario, stepmpc.app.summary)."""

import math

import numpy as np
import pytest

from stepmpc.config.scenario import load_scenario
from stepmpc.app.summary import terrain_slope_errors


def test_the_slope_scenario_rises_8_degrees_after_its_start():
    terrain = load_scenario("slope").terrain
    assert terrain.slope_along(0.2, 0.0, 0.0) == pytest.approx(0.0)
    assert terrain.slope_along(1.0, 0.3, 0.0) == pytest.approx(terrain.slope, rel=1e-9)  # 8 degrees
    assert terrain.slope_along(1.0, 0.3, math.pi) == pytest.approx(-terrain.slope, rel=1e-9)  # downhill
    assert terrain.slope_along(1.0, 0.3, math.pi / 2) == pytest.approx(0.0)  # across
    assert terrain.amplitude_at(1.5) == pytest.approx(math.tan(terrain.slope) * (1.5 - terrain.x_start))


def test_the_wave_fields_slope_is_its_derivative_and_its_amplitude_ramps():
    terrain = load_scenario("wavefield").terrain
    x = terrain.x_start + terrain.ramp_length + 0.3  # past the ramp: A sin(k s)
    k = 2 * math.pi / terrain.wavelength
    expected = math.atan(terrain.amplitude * k * math.cos(k * (x - terrain.x_start)))
    assert terrain.slope_along(x, 0.0, 0.0) == pytest.approx(expected, rel=1e-6)
    assert terrain.amplitude_at(terrain.x_start + 0.5 * terrain.ramp_length) == pytest.approx(0.5 * terrain.amplitude)
    assert terrain.amplitude_at(100.0) == pytest.approx(terrain.amplitude)
    assert terrain.amplitude_at(-1.0) == 0.0


def test_slope_errors_compare_at_the_true_contact_point():
    terrain = load_scenario("slope").terrain
    slope = terrain.slope  # 8 degrees
    # The estimate's odometry has drifted 0.5 m back: its sole at x = 0.3 m is truly at 0.8 m,
    # on the slope; the estimate says 7 degrees.
    estimates = {"time": np.array([1.0]), "sole": np.array([[0.3, 0.0, 0.0]]), "heading": np.array([0.0]),
                 "slope": np.array([math.radians(7.0)])}
    time = np.array([0.0, 1.0, 2.0])
    truth_com = np.array([[0.8, 0.0, 0.6]] * 3)
    est_com = truth_com - [0.5, 0.0, 0.0]
    errors = terrain_slope_errors(terrain, estimates, time, est_com, time, truth_com)
    np.testing.assert_allclose(errors, [math.radians(7.0) - slope], rtol=1e-6)

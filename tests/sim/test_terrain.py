"""The heightfield PyBullet collides with equals the analytic terrain within 1 mm."""

import numpy as np
import pybullet
import pytest

from stepmpc.config.scenario import load_scenario
from stepmpc.sim.terrain import load_terrain


@pytest.mark.parametrize("name", ["wavefield", "slope"])
def test_heightfield_matches_analytic_terrain(name):
    terrain = load_scenario(name).terrain
    client = pybullet.connect(pybullet.DIRECT)
    try:
        load_terrain(terrain, client, 0.9, 0.003)
        rng = np.random.default_rng(3)
        x = rng.uniform(terrain.x_min + 0.1, terrain.x_max - 0.1, 400)
        y = rng.uniform(-terrain.half_width + 0.1, terrain.half_width - 0.1, 400)
        top, bottom = [[a, b, 10.0] for a, b in zip(x, y)], [[a, b, -10.0] for a, b in zip(x, y)]
        hits = pybullet.rayTestBatch(top, bottom, physicsClientId=client)
    finally:
        pybullet.disconnect(client)
    z = np.array([hit[3][2] for hit in hits])
    assert all(hit[0] >= 0 for hit in hits)
    assert np.max(np.abs(z - terrain.height(x, y))) < 1e-3
    assert np.ptp(z) > 0.05  # the terrain is not flat where it is sampled


def test_wavefield_amplitude_grows_along_the_path():
    terrain = load_scenario("wavefield").terrain
    def peak(start):
        x = np.linspace(start, start + terrain.wavelength, 1001)
        return np.abs(terrain.height(x)).max()

    end = terrain.x_start + terrain.ramp_length
    assert peak(terrain.x_start) < 0.5 * peak(end - terrain.wavelength)
    assert peak(end) == pytest.approx(terrain.amplitude, rel=1e-3)
    assert terrain.height(terrain.x_start - 0.2) == 0.0

"""The generated TSC (`[tsc] implementation = "generated"`: the C of `stepmpc codegen`, with the
generated LMPC in the same process) in lockstep against the emulator, on the `walk` and `push`
scenarios: the outcomes of the Python TSC (runtime/tsc.py, solving with DAQP as the generated one
does)."""

import numpy as np
import pytest

from stepmpc.config import load_config
from stepmpc.runtime.tsc_generated import GeneratedTsc

from runtime_closed_loop import run

IMPLEMENTATIONS = {"python": ['tsc.implementation="python"', 'tsc.solver.backend="daqp"'],
                   "generated": ['tsc.implementation="generated"']}


def runs(scenario: str, seconds: float) -> dict:
    """The scenario run with each implementation, LMPC stepping, seed 0."""
    results = {}
    for name, overrides in IMPLEMENTATIONS.items():
        result = run(load_config(overrides=overrides), scenario, seconds, strategy="lmpc")
        assert isinstance(result.controller.tsc, GeneratedTsc) == (name == "generated")
        results[name] = result
    return results


def test_walks_as_the_python_tsc_does():
    results = runs("walk", 7.0)  # 0.5 m/s commanded from t = 1 s
    velocities = {}
    for name, result in results.items():
        assert result.fall is None, (name, result.fall)
        counters = result.controller.counters
        assert counters.qp_failures == 0, name
        velocities[name] = result.mean_velocity(4.0, 7.0)
        assert abs(velocities[name][0] - 0.5) < 0.05, (name, velocities[name])
        assert abs(velocities[name][1]) < 0.05, (name, velocities[name])
    print({name: (v, results[name].controller.counters.touchdowns) for name, v in velocities.items()})
    np.testing.assert_allclose(velocities["generated"], velocities["python"], atol=0.01)
    steps = [results[name].controller.counters.touchdowns for name in IMPLEMENTATIONS]
    assert abs(steps[0] - steps[1]) <= 1, steps


def test_recovers_from_the_papers_push_as_the_python_tsc_does():
    results = runs("push", 3.5)  # 140 N forward for 0.2 s at the top of the torso from t = 1 s
    for name, result in results.items():
        assert result.fall is None, (name, result.fall)
        assert result.controller.counters.touchdowns >= 2, name  # it had to step
        assert result.base[:, 0].max() > 0.3, name  # pushed well beyond its feet
        assert result.controller.gait.mode == "stand", name  # and at rest again
        assert np.linalg.norm(result.mean_velocity(3.0, 3.5)) < 0.02, name
    print({name: (r.controller.counters.touchdowns, r.controller.counters.qp_failures, r.base[:, 0].max())
           for name, r in results.items()})
    reach = [results[name].base[:, 0].max() for name in IMPLEMENTATIONS]
    assert reach[0] == pytest.approx(reach[1], abs=0.02)

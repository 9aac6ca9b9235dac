"""`stepmpc bench lmpc`'s accuracy-matched peer: the loosest tolerance whose plans are at least as
accurate as the generated solver's on every measure (the bench itself is not run here: timing)."""

from stepmpc.app.bench_lmpc import matched_eps


def errors(com, force):
    return {"com_m": {"max": com, "median": com / 10}, "force_n": {"max": force, "median": force / 10}}


def test_the_loosest_tolerance_at_least_as_accurate_on_every_measure():
    generated = errors(1e-3, 3.0)
    peers = {1e-5: errors(1e-5, 0.1), 1e-4: errors(1e-4, 0.3), 1e-3: errors(9e-4, 1.5)}
    assert matched_eps(generated, peers) == 1e-3


def test_one_measure_less_accurate_rules_a_tolerance_out():
    generated = errors(8e-4, 3.0)
    peers = {1e-5: errors(1e-5, 0.1), 1e-4: errors(1e-4, 0.3), 1e-3: errors(9e-4, 1.5)}
    assert matched_eps(generated, peers) == 1e-4  # 1e-3's CoM error is larger than the generated's


def test_none_when_no_tolerance_is_as_accurate():
    assert matched_eps(errors(1e-6, 0.01), {1e-5: errors(1e-5, 0.1)}) is None

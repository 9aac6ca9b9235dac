"""Bad LMPC settings are refused with a message naming file, key and reason."""

import shutil

import pytest

from stepmpc.config import REPO_ROOT, ConfigError, load_config


@pytest.mark.parametrize("old, new, fragments", [
    ("horizon = 10", "horizon = 0", ("lmpc.toml", "horizon", ">= 1")),
    ("friction = 0.6", "friction = 0.0", ("friction", "> 0")),
    ("n_leg_extension = 4", "n_leg_extension = 10", ("n_leg_extension", "below horizon")),
    ("big_m = 10.0", "big_m = 0.3", ("big_m", "must exceed r_max")),
    ("delta_c_max = [0.4, 0.4, 0.2]", "delta_c_max = [0.4, 0.3]", ("delta_c_max", "3 elements")),
    ("alpha = 1.6", "alpha = 2.5", ("osqp.alpha", "< 2.0")),
    ("footstep = [1e4, 1e5, 1e4]", "footstep = [1e4, -1.0, 1e4]", ("footstep", "> 0")),
    ("max_iter = 1000", "max_iter = 10.5", ("max_iter", "integer")),
])
def test_bad_lmpc_value(tmp_path, old, new, fragments):
    target = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", target)
    path = target / "lmpc.toml"
    assert old in path.read_text()
    path.write_text(path.read_text().replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_config(target)
    for fragment in fragments:
        assert fragment in str(info.value), str(info.value)

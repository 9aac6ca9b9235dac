"""`stepmpc codegen` is deterministic, and `--check` notices a model edit until regeneration."""

import shutil

import pytest

from stepmpc.app.cli import main
from stepmpc.codegen import pipeline
from stepmpc.config import REPO_ROOT, load_config


def test_repository_generated_is_fresh(capsys):
    assert main(["codegen", "--check"]) == 0


def _heavier_torso(copy, kilograms: float) -> None:
    """Make the torso of the copy's robot.toml `kilograms` heavier than it is there."""
    torso = copy.link_index("torso")
    copy.edit("robot.toml", {f"link[{torso}].mass": lambda mass: mass + kilograms})


def test_deterministic_and_stale_detection(tmp_path, config_copy):
    copy = config_copy()
    config_dir = copy.directory
    out = tmp_path / "generated"
    pipeline.generate(load_config(config_dir), out)
    first = pipeline.output_hashes(out)
    pipeline.generate(load_config(config_dir), out)
    assert pipeline.output_hashes(out) == first
    assert first == pipeline.output_hashes(REPO_ROOT / "generated")  # same inputs as the repository's

    _heavier_torso(copy, 1.0)
    with pytest.raises(pipeline.StaleError, match="config.robot"):
        pipeline.check(load_config(config_dir), out)
    assert main(["--config", str(config_dir), "codegen", "--check", "--output", str(out)]) == 1
    pipeline.generate(load_config(config_dir), out)
    assert main(["--config", str(config_dir), "codegen", "--check", "--output", str(out)]) == 0


def test_tsc_settings_stale_the_tree_except_the_runtime_only_ones(tmp_path, config_copy):
    """The generated TSC embeds config/tsc.toml but for `RUNTIME_ONLY`: changing those (which
    code runs, the Python TSC's solver, the drivers' damping) leaves the tree fresh."""
    copy = config_copy()
    out = tmp_path / "generated"
    shutil.copytree(REPO_ROOT / "generated", out)
    copy.edit("tsc.toml", {"joint_kd": 0.5, "implementation": "generated", "solver.backend": "daqp",
                           "solver.osqp.eps_abs": 1e-4})
    pipeline.check(load_config(copy.directory), out)
    copy.edit("tsc.toml", {"swing_foot.kp": 800.0})
    with pytest.raises(pipeline.StaleError, match=r"changed input\(s\) config.tsc;"):
        pipeline.check(load_config(copy.directory), out)


def test_hand_edit_is_detected(tmp_path):
    out = tmp_path / "generated"
    shutil.copytree(REPO_ROOT / "generated", out)
    path = out / "src" / "stepmpc_lmpc.c"
    path.write_text(path.read_text() + "\n")
    with pytest.raises(pipeline.StaleError, match="modified after generation"):
        pipeline.check(load_config(), out)


def test_binding_rebuilds_when_generated_changes(tmp_path, config_copy, problems):
    """`shared_library` builds a missing library and rebuilds after a regeneration; LmpcSolver
    loads the new one."""
    from stepmpc.codegen.build import shared_library
    from stepmpc.runtime.lmpc import LmpcSolver

    copy = config_copy()
    config_dir = copy.directory
    out, build_root = tmp_path / "generated", tmp_path / "build"
    pipeline.generate(load_config(config_dir), out)
    before = LmpcSolver(shared_library("native", out, build_root))
    first = before.solve(problems[3])
    _heavier_torso(copy, 4.0)
    pipeline.generate(load_config(config_dir), out)
    after = LmpcSolver(shared_library("native", out, build_root))
    assert after.library_path != before.library_path
    second = after.solve(problems[3])
    assert first.status.usable and second.status.usable
    assert abs(second.u[0, 2] - first.u[0, 2]) > 10.0  # 4 kg heavier robot: more vertical force


def test_runtime_bindings_need_no_casadi():
    import subprocess
    import sys

    code = ("import sys; sys.modules['casadi'] = None; "
            "from stepmpc.config import load_config; from stepmpc.model import RobotModel; "
            "from stepmpc.runtime.lmpc import LmpcSolver; from stepmpc.runtime.tsc_generated import GeneratedTsc; "
            "c = load_config(); s = LmpcSolver(); t = GeneratedTsc(RobotModel(c.robot), c.tsc); print(s.horizon, t.n)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"{load_config().lmpc.horizon} 36"

"""`stepmpc codegen` is deterministic, and `--check` notices a model edit until regeneration."""

import shutil

import pytest

from stepmpc.cli import main
from stepmpc.codegen import pipeline
from stepmpc.config import REPO_ROOT, load_config


def test_repository_generated_is_fresh(capsys):
    assert main(["codegen", "--check"]) == 0


def test_deterministic_and_stale_detection(tmp_path):
    config_dir = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config_dir)
    out = tmp_path / "generated"
    pipeline.generate(load_config(config_dir), out)
    first = pipeline.output_hashes(out)
    pipeline.generate(load_config(config_dir), out)
    assert pipeline.output_hashes(out) == first
    assert first == pipeline.output_hashes(REPO_ROOT / "generated")  # same inputs as the repository's

    robot = config_dir / "robot.toml"
    robot.write_text(robot.read_text().replace("mass = 8.52", "mass = 9.52", 1))
    with pytest.raises(pipeline.StaleError, match="config.robot"):
        pipeline.check(load_config(config_dir), out)
    assert main(["--config", str(config_dir), "codegen", "--check", "--output", str(out)]) == 1
    pipeline.generate(load_config(config_dir), out)
    assert main(["--config", str(config_dir), "codegen", "--check", "--output", str(out)]) == 0


def test_hand_edit_is_detected(tmp_path):
    out = tmp_path / "generated"
    shutil.copytree(REPO_ROOT / "generated", out)
    path = out / "src" / "stepmpc_lmpc.c"
    path.write_text(path.read_text() + "\n")
    with pytest.raises(pipeline.StaleError, match="modified after generation"):
        pipeline.check(load_config(), out)

"""`ensure_built` builds under the build dir's exclusive lock and checks again once it holds it:
processes that need the libraries at once (a campaign's sessions) build one at a time, and a
process that waited finds the build done (two building one directory together broke it). The
lock is flock's, held per open file, so a second open in this process stands for another process."""

import fcntl
from pathlib import Path

import pytest

from stepmpc.codegen import build as build_module


def held_by_another(lock_path: Path) -> bool:
    with open(lock_path, "a") as other:
        try:
            fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(other, fcntl.LOCK_UN)
        return False


def test_the_build_runs_under_the_lock_and_releases_it(tmp_path, monkeypatch):
    lock_path = tmp_path / "lmpc-native.lock"
    seen = []

    def fake_build(target, source, build_root):
        seen.append(held_by_another(lock_path))
        return build_root / f"lmpc-{target}"

    monkeypatch.setattr(build_module, "built_library", lambda *args: None)
    monkeypatch.setattr(build_module, "build", fake_build)
    assert build_module.ensure_built("native", None, tmp_path) == tmp_path / "lmpc-native"
    assert seen == [True]  # another process would have waited during the build
    assert not held_by_another(lock_path)  # and may take it now


def test_a_build_done_while_waiting_is_not_done_again(tmp_path, monkeypatch):
    answers = iter([None, tmp_path / "lmpc-native" / "libstepmpc_lmpc.so"])  # missing, then built by another
    monkeypatch.setattr(build_module, "built_library", lambda *args: next(answers))
    monkeypatch.setattr(build_module, "build", lambda *args: pytest.fail("built again"))
    assert build_module.ensure_built("native", None, tmp_path) == tmp_path / "lmpc-native"

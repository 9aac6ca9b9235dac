"""Where the product's files are found (`stepmpc.paths`), in this checkout and, simulated, in an
installed package; `stepmpc config init` copies the default configuration for a user to edit.
The wheel itself is checked by .ci/run (built, installed in a fresh venv, run elsewhere)."""

import importlib.util
import shutil
from pathlib import Path

import pytest

from stepmpc import paths
from stepmpc.app.cli import main
from stepmpc.codegen import pipeline
from stepmpc.config import load_config
from stepmpc.lmpc_library import build_dir, generated_dir

CHECKOUT = Path(__file__).resolve().parents[2]


def test_checkout_uses_its_own_config_generated_and_build():
    assert paths.IN_CHECKOUT and paths.REPO_ROOT == CHECKOUT
    assert paths.default_config_dir() == CHECKOUT / "config"
    assert paths.packaged_generated_dir() == paths.codegen_output_dir() == paths.generated_dir() == CHECKOUT / "generated"
    assert generated_dir() == CHECKOUT / "generated"
    assert build_dir("native") == CHECKOUT / "build" / "lmpc-native"
    assert all(paths.source_file(name) == CHECKOUT / name and (CHECKOUT / name).is_file() for name in pipeline.SOURCES)


def _installed_paths(site: Path):
    """stepmpc.paths as it behaves from an installed package: the module loaded from a copy at
    site/stepmpc/paths.py, a site-packages layout."""
    (site / "stepmpc").mkdir(parents=True)
    shutil.copy(Path(paths.__file__), site / "stepmpc" / "paths.py")
    spec = importlib.util.spec_from_file_location("installed_paths", site / "stepmpc" / "paths.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_installed_package_reads_its_data_and_writes_to_user_dirs(tmp_path, monkeypatch):
    site = tmp_path / "site-packages"
    installed = _installed_paths(site)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    package = site.resolve() / "stepmpc"
    assert not installed.IN_CHECKOUT and installed.REPO_ROOT is None
    assert installed.default_config_dir() == package / "data" / "config"
    assert installed.build_root() == tmp_path / "cache" / "stepmpc" / "build"
    user_tree = tmp_path / "data" / "stepmpc" / "generated"
    assert installed.codegen_output_dir() == user_tree
    # The packaged tree until the user's codegen has written one, then the user's.
    assert installed.generated_dir() == package / "data" / "generated"
    user_tree.mkdir(parents=True)
    (user_tree / "manifest.json").write_text("{}")
    assert installed.generated_dir() == user_tree
    # The manifest's source keys keep their checkout names; the wheel holds core/ at stepmpc/.
    assert installed.source_file("core/lmpc_abi.py") == package / "lmpc_abi.py"
    assert installed.source_file("codegen/c/stepmpc_lmpc.c") == package / "codegen" / "c" / "stepmpc_lmpc.c"
    # A relative XDG value is invalid (XDG spec) and falls back to the home directory's default.
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert installed.build_root() == tmp_path / "home" / ".cache" / "stepmpc" / "build"


def _files(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def test_config_init_copies_every_default_file(tmp_path, capsys):
    target = tmp_path / "empty"
    target.mkdir()  # an existing empty directory is accepted, as a new one is
    assert main(["config", "init", str(target)]) == 0
    copied = _files(target)
    assert copied == _files(CHECKOUT / "config") and "scenarios/walk.toml" in copied
    assert load_config(target) == load_config()
    assert main(["config", "init", str(tmp_path / "new" / "dir")]) == 0
    assert _files(tmp_path / "new" / "dir") == copied


@pytest.mark.parametrize("kind", ["non-empty directory", "file"])
def test_config_init_refuses_what_it_would_overwrite(tmp_path, capsys, kind):
    target = tmp_path / "target"
    if kind == "file":
        target.write_text("mine")
    else:
        target.mkdir()
        (target / "robot.toml").write_text("mine")
    assert main(["config", "init", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(target) in err and "Traceback" not in err
    assert (target.read_text() if kind == "file" else (target / "robot.toml").read_text()) == "mine"

"""The aarch64 build, run under qemu-aarch64, gives the native results bitwise (both builds use
-ffp-contract=off): the LMPC's and the TSC's. .ci/run installs gcc-aarch64-linux-gnu and qemu-user
so that CI runs this."""

import shutil
import subprocess

import numpy as np
import pytest

from stepmpc.codegen.build import build, ensure_built

from test_tsc_generated import gait_problems, problem_vector, run_tsc_test

CROSS_TOOLS = ("aarch64-linux-gnu-gcc", "qemu-aarch64")
QEMU = ["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"]

pytestmark = pytest.mark.skipif(any(shutil.which(t) is None for t in CROSS_TOOLS),
                                reason="cross tools absent: apt-get install gcc-aarch64-linux-gnu qemu-user")


@pytest.fixture(scope="module")
def cross(tmp_path_factory):
    """The aarch64 build of generated/."""
    return build("aarch64", build_root=tmp_path_factory.mktemp("aarch64"))


@pytest.mark.parametrize("lmpc_solver", ["osqp", "condensed_daqp"])
def test_aarch64_lmpc_matches_native(tmp_path, cross, vectors, solver, lmpc_solver):
    native = ensure_built("native")
    params = tmp_path / "params.bin"
    vectors[:30].astype("<f8").tofile(params)
    subprocess.run([str(native / "lmpc_test"), str(params), str(tmp_path / "native.bin"), lmpc_solver], check=True,
                   capture_output=True)
    subprocess.run([*QEMU, str(cross / "lmpc_test"), str(params), str(tmp_path / "aarch64.bin"), lmpc_solver],
                   check=True, capture_output=True)
    a = np.fromfile(tmp_path / "native.bin")
    b = np.fromfile(tmp_path / "aarch64.bin")
    assert a.size == 30 * (2 + solver.n_variables)
    records = a.reshape(30, -1)
    assert np.all(records[:, 0] == 1.0)  # every problem solved
    assert np.array_equal(a, b)


def test_aarch64_tsc_matches_native(tmp_path, cross, robot_model):
    problems = np.array([problem_vector(*p) for p in gait_problems(robot_model, 40, seed=23)])
    native = run_tsc_test([str(ensure_built("native") / "tsc_test")], problems, tmp_path, "native.bin")
    aarch64 = run_tsc_test([*QEMU, str(cross / "tsc_test")], problems, tmp_path, "aarch64.bin")
    assert np.all(native[:, 0] == 1.0)  # every problem solved
    assert np.array_equal(native, aarch64)

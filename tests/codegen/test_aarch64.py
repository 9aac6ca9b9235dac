"""The aarch64 build, run under qemu-aarch64, gives the native results bitwise (both builds use
-ffp-contract=off). .ci/run installs gcc-aarch64-linux-gnu and qemu-user so that CI runs this."""

import shutil
import subprocess

import numpy as np
import pytest

from stepmpc.codegen.build import build, ensure_built

CROSS_TOOLS = ("aarch64-linux-gnu-gcc", "qemu-aarch64")


@pytest.mark.skipif(any(shutil.which(t) is None for t in CROSS_TOOLS),
                    reason="cross tools absent: apt-get install gcc-aarch64-linux-gnu qemu-user")
def test_aarch64_matches_native(tmp_path, vectors, solver):
    cross = build("aarch64", build_root=tmp_path)
    native = ensure_built("native")
    params = tmp_path / "params.bin"
    vectors[:30].astype("<f8").tofile(params)
    subprocess.run([str(native / "lmpc_test"), str(params), str(tmp_path / "native.bin")], check=True,
                   capture_output=True)
    subprocess.run(["qemu-aarch64", "-L", "/usr/aarch64-linux-gnu", str(cross / "lmpc_test"), str(params),
                    str(tmp_path / "aarch64.bin")], check=True, capture_output=True)
    a = np.fromfile(tmp_path / "native.bin")
    b = np.fromfile(tmp_path / "aarch64.bin")
    assert a.size == 30 * (2 + solver.n_variables)
    records = a.reshape(30, -1)
    assert np.all(records[:, 0] == 1.0)  # every problem solved
    assert np.array_equal(a, b)

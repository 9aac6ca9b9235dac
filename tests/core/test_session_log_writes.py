"""Logs are written atomically (stepmpc.session_log.write_atomically): complete or absent."""

import numpy as np
import pytest

from stepmpc.session_log import SessionRecorder, partial_path, read_log, write_atomically


def test_a_log_write_that_fails_midway_keeps_the_previous_log_and_leaves_no_partial_file(tmp_path):
    path = tmp_path / "emulator.npz"
    SessionRecorder({"run": 1}).write(path)
    with pytest.raises(RuntimeError, match="midway"):
        with write_atomically(path) as stream:
            stream.write(b"PK\x03\x04")
            raise RuntimeError("midway")
    assert read_log(path).meta == {"run": 1}
    assert not partial_path(path).exists()


def test_a_log_is_renamed_onto_its_path_once_complete(tmp_path):
    path = tmp_path / "runtime.npz"
    with write_atomically(path) as stream:
        np.savez_compressed(stream, x=np.arange(3))
        assert not path.exists() and partial_path(path).exists()
    with np.load(path) as data:
        assert data["x"].tolist() == [0, 1, 2]
    assert not partial_path(path).exists()

"""A bad command-line value ends the command with one line naming it and a non-zero exit code,
never a traceback."""

import socket
import subprocess
import sys

import pytest

CASES = [
    (["sim", "--scenario", "stand", "--seed", "-1"], "--seed: must be >= 0 (got -1)"),
    (["session", "--scenario", "stand", "--seed", "-1"], "--seed: must be >= 0 (got -1)"),
    (["session", "--scenario", "stand", "--duration", "-1"], "--duration: must be > 0 s (got -1.0)"),
    (["sim", "--scenario", "stand", "--listen", "bogus"], "listening on ['bogus']"),
    (["sim", "--scenario", "stand", "--listen", "tcp/127.0.0.1:99999"], "invalid port value"),
    (["runtime", "--connect", "junk"], "connecting to ['junk']"),
]


def _stepmpc(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "stepmpc.app.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def _assert_one_line(result, expected: str) -> None:
    assert result.returncode != 0
    assert "Traceback" not in result.stderr, result.stderr
    assert expected in result.stderr.strip().splitlines()[-1], result.stderr


@pytest.mark.parametrize("args, expected", CASES, ids=[" ".join(args[:1] + args[-2:]) for args, _ in CASES])
def test_a_bad_value_is_one_line(tmp_path, args, expected):
    _assert_one_line(_stepmpc(*args, cwd=tmp_path), expected)


def test_an_occupied_listen_endpoint_is_one_line(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        endpoint = f"tcp/127.0.0.1:{taken.getsockname()[1]}"
        result = _stepmpc("sim", "--scenario", "stand", "--listen", endpoint, cwd=tmp_path)
    _assert_one_line(result, "Address already in use")

"""Issue 13's goals in lockstep sessions (the rest of the grid: `stepmpc experiment faults`, README,
Faults): with 5 % of the sensor packets and 5 % of the commands lost the LMPC walks the 20 s at
0.5 m/s within 10 %; the emulator's torso 10 % heavier than the controller's model, it survives
the paper's 28 N s standing push; and under every link fault at once (loss, duplicates,
reordering, +-1 tick of jitter) it survives the push, and the run is byte-identical when repeated."""

import pytest

from stepmpc.app.session import run_session

LOSS_EACH_WAY = ["hardware.faults.sensor.loss=0.05", "hardware.faults.command.loss=0.05"]
TRACKING_TOLERANCE = 0.10


def _session(tmp_path, name: str, scenario: str, sim_overrides: list[str]) -> dict:
    return run_session(scenario, "lmpc", out_dir=tmp_path / name, plots=False, progress=None,
                       sim_overrides=sim_overrides)


def test_walks_within_ten_percent_with_five_percent_loss_each_way(tmp_path):
    summary = _session(tmp_path, "walk", "walk", LOSS_EACH_WAY)
    assert summary["survived"], summary["fall"]
    forward = summary["velocity_tracking"]["forward"]
    assert abs(forward["measured"] - forward["commanded"]) <= TRACKING_TOLERANCE * forward["commanded"], forward
    faults = summary["faults"]
    ticks = summary["duration_s"] * 500.0
    # The faults did happen, at about their rate (a 4-sigma band), and every loss was a deadline miss.
    for kind in ("sensor_lost", "command_lost"):
        assert abs(faults[kind] / ticks - 0.05) < 4 * (0.05 * 0.95 / ticks) ** 0.5, faults
    assert summary["deadline_misses"] >= faults["sensor_lost"], summary


def test_survives_the_paper_push_with_a_ten_percent_heavier_torso(tmp_path, config):
    torso = [link.name for link in config.robot.links].index("torso")
    mass = config.robot.links[torso].mass * 1.1
    summary = _session(tmp_path, "push", "push", [f"robot.link[{torso}].mass={mass!r}"])
    assert summary["survived"], summary["fall"]
    assert summary["sim_overrides"] == [f"robot.link[{torso}].mass={mass!r}"]


def test_every_link_fault_at_once_is_survived_and_deterministic(tmp_path):
    faults = LOSS_EACH_WAY + ["hardware.faults.sensor.duplicate=0.02", "hardware.faults.command.duplicate=0.02",
                              "hardware.faults.sensor.reorder=0.02", "hardware.faults.command.reorder=0.02",
                              "hardware.faults.latency_jitter_ticks=1"]
    first = _session(tmp_path, "first", "push", faults)
    second = _session(tmp_path, "second", "push", faults)
    assert first["survived"], first["fall"]
    assert all(first["faults"][kind] > 0 for kind in ("sensor_lost", "command_lost", "sensor_duplicated",
                                                       "command_duplicated", "sensor_reordered",
                                                       "command_reordered", "command_superseded")), first["faults"]
    assert (tmp_path / "first" / "emulator.npz").read_bytes() == (tmp_path / "second" / "emulator.npz").read_bytes()

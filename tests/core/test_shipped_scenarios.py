"""Every shipped scenario (config/scenarios/*.toml, the Quickstart's `default` among them) loads
through the real loader and describes a run the emulator can start and finish."""

from stepmpc.config.scenario import load_scenario


def test_shipped_scenario_describes_a_run(shipped_scenario, robot, robot_model):
    scenario = load_scenario(shipped_scenario)
    assert scenario.name == shipped_scenario  # `stepmpc sim --scenario NAME` and the session directory agree
    assert scenario.description.strip()
    assert scenario.duration > 0.0
    links = {link.name for link in robot.links}
    for push in scenario.pushes:
        assert push.link in links
        assert push.start + push.duration <= scenario.duration, "a push cut short by the end of the run"
    for step in scenario.velocity:
        assert step.time < scenario.duration, "a velocity command that never takes effect"
    # Standing still at the start must not count as a fall.
    standing_base_height = robot_model.nominal_configuration[2] + scenario.initial.height_offset
    assert scenario.fall.min_torso_height < standing_base_height

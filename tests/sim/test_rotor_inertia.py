"""Rotor inertia in PyBullet (no armature there): the disc-rotor inflation brings every joint's
acceleration response to a torque step near Pinocchio's with armature."""

import numpy as np

from stepmpc.sim.rotor import rotor_inertia_effect


def test_all_links_inflation_tracks_armature(robot):
    effect = rotor_inertia_effect(robot)
    modes = effect["modes"]
    # Without any correction the ankle answers a torque step ~50x too fast (foot Iyy << rotor J).
    assert modes["none"]["worst_factor"] > 20.0
    ankle = effect["joints"].index("left_ankle_pitch")
    assert 0.5 < modes["foot_link"]["ratio"][ankle] < 3.0
    assert modes["all_links"]["worst_factor"] < 2.5
    # PyBullet without inflation is Pinocchio without armature (the same rigid bodies).
    none_ratio = np.array(modes["none"]["ratio"])
    expected = np.array(effect["pinocchio_no_armature"]) / np.array(effect["pinocchio_armature"])
    assert np.allclose(none_ratio, expected, rtol=1e-6)

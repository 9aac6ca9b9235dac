"""stepmpc.runtime: the controller process (Ding et al. 2022, sec. II-III).

`controller.Controller` is the whole controller as a pure function of packets; it combines
`estimator` (IMU + leg-kinematics Kalman filter), `gait` (schedule, eta), `agf` (eq. (15)),
`stepping` (capture point, bounded or not), `planner` (the LMPC through the `lmpc` binding),
`swing` (swing-foot trajectories) and `tsc` (the full-body task-space QP, eq. (14)).
Nothing here imports the emulator or PyBullet.
"""

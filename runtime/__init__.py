"""stepmpc.runtime: the controller process (Ding et al. 2022, sec. II-III).

`controller.Controller` is the whole controller as a pure function of packets; it combines
`estimator` (IMU + leg-kinematics Kalman filter), `terrain` (the plane under the stance foot),
`agf` (eq. (15)), `supervisor` (stand/walk transitions over the `gait` schedule, velocity trim),
a stepping strategy (`strategy`: capture point of `stepping`, bounded or not; `lmpc_stepping`:
`planner`, the LMPC through the `lmpc` binding, inside the tick or on `lmpc_worker`'s thread),
`references` (with `swing`'s swing-foot trajectories) and `tsc` (the full-body task-space QP,
eq. (14)).
Nothing here imports the emulator or PyBullet.
"""

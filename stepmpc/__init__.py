"""stepmpc: humanoid walking with footstep adaptation via linear MPC (Ding et al. 2022).

Packages: `stepmpc` (this core: config, robot model, messages shared by both processes),
`stepmpc.codegen` (CasADi -> C LMPC + OSQP), `stepmpc.sim` (PyBullet hardware emulator),
`stepmpc.runtime` (the controller process). Units SI; frames x forward, y left, z up.
"""

__version__ = "0.1.0"

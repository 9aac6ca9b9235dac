"""stepmpc: humanoid walking with footstep adaptation via linear MPC (Ding et al. 2022).

Layers, lowest first (a module imports only from its own layer or below; the folder of each is
in brackets):
- `stepmpc` [core/]: what every process shares: configuration, robot model, message schema, the
  Zenoh link, the session log format, the LMPC's C ABI and where its library is built, small
  helpers (statistics, command-line options);
- `stepmpc.codegen` [codegen/] (CasADi -> C LMPC + OSQP), `stepmpc.runtime` [runtime/] (the
  controller process), `stepmpc.sim` [sim/] (the PyBullet hardware emulator): each stands on the
  core only;
- `stepmpc.app` [app/] (the `stepmpc` command, sessions, summary, plots, benchmarks) and
  `stepmpc.experiments` [experiments/] on top.
Units SI; frames x forward, y left, z up.
"""

__version__ = "0.1.0"

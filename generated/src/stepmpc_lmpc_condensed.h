/* stepmpc_lmpc_condensed: the LMPC's QP condensed and solved by DAQP, internal to the LMPC library
 * (stepmpc_lmpc.c calls it for STEPMPC_LMPC_SOLVER_CONDENSED_DAQP; the method is described in
 * stepmpc_lmpc_condensed.c). Copied verbatim into generated/src by `stepmpc codegen`. */
#ifndef STEPMPC_LMPC_CONDENSED_H
#define STEPMPC_LMPC_CONDENSED_H

#include "stepmpc_lmpc.h"

/* Set up the solver once per process (DAQP allocates its workspace here, the only allocation) and
 * reset its warm start. Returns 0, or -1 (out of memory, or a QP pattern that cannot be condensed). */
int stepmpc_lmpc_condensed_init(void);

/* Solve the QP whose data stepmpc_lmpc_fill put in ws (P_x, q, A_x, l, u). On success (returned
 * STEPMPC_LMPC_SOLVED or _SOLVED_INACCURATE) writes ws->z (the sparse QP's scaled z), ws->objective
 * (physical), ws->primal_residual; always ws->iterations (DAQP's) and ws->dual_residual (0).
 * Returns a stepmpc_lmpc_status; a failed solve resets the warm start. */
int stepmpc_lmpc_condensed_solve(stepmpc_lmpc_workspace *ws);

#endif /* STEPMPC_LMPC_CONDENSED_H */

/* stepmpc_lmpc_condensed: the LMPC's QP solved by condensing and DAQP (STEPMPC_LMPC_SOLVER_CONDENSED_DAQP
 * of stepmpc_lmpc.h). Internal to the LMPC library (stepmpc_lmpc_condensed.h); its own translation
 * unit because DAQP's headers and OSQP's share generic names (types.h). Copied verbatim into
 * generated/src by `stepmpc codegen`.
 *
 * The sparse QP of stepmpc_lmpc.h, z = [x_1 .. x_N, u~_0 .. u~_{N-1}, delta_c_1, delta_c_2], has its
 * dynamics rows first (eq. (8): x_{k+1} - A_k x_k - B_k u_k - A_c,k jump_k = d_k) and its states
 * first, so E_x is lower block-bidiagonal: lmpc_condense.h eliminates x (N NX = 150 variables, 150
 * rows), leaving the inputs and the two steps (66 variables) and the other rows (cone, leg
 * extension, step size, plane: 116; the equalities l = u among them DAQP's immutable active rows):
 *     minimise 1/2 w'Hw + f'w   subject to   bl <= G w <= bu,
 * handed to DAQP (a dual active-set method) as its least-distance problem
 *     minimise 1/2 |y|^2        subject to   bl + M v <= M y <= bu + M v,   M = G R^-1, v = R^-T f,
 * (H = R'R; lmpc_condense_ldp forms it exploiting G's sparsity, so DAQP sees an identity Hessian
 * and does no factorisation of its own), solved exactly, warm-started from the active set of the
 * previous solve. The solution goes back into ws->z in the sparse QP's layout. */
#include "stepmpc_lmpc_condensed.h"

#include <string.h>

#include "api.h"    /* DAQP: setup, solve */
#include "utils.h"  /* DAQP: daqp_update_ldp, which replaces the data of a set-up problem */
#include "lmpc_condense.h"
#include "stepmpc_lmpc_casadi.h"

#define NX_ELIMINATED (STEPMPC_LMPC_N * STEPMPC_LMPC_NX)  /* the states x_1..x_N */
#define NW (STEPMPC_LMPC_NZ - NX_ELIMINATED)               /* inputs and steps */
#define MR (STEPMPC_LMPC_NC - STEPMPC_LMPC_NROWS_DYNAMICS)  /* rows left after the dynamics */
/* DAQP's active-set changes per solve at most: a cold solve of the bench's problems takes 1-20. */
#define DAQP_ITERATION_LIMIT 500
/* DAQP's flags of an equality row: active and immutable (it never leaves the active set). */
#define EQUALITY_SENSE (DAQP_ACTIVE | DAQP_IMMUTABLE)

#if STEPMPC_LMPC_Z_X != 0 || STEPMPC_LMPC_ROWS_DYNAMICS != 0 || STEPMPC_LMPC_NROWS_DYNAMICS != NX_ELIMINATED
#error "condensing needs the states first in z and their dynamics rows first in A (formulation.py)"
#endif

/* One solver per process, as OSQP's static workspace (stepmpc_lmpc.h). */
static struct {
    int ready;              /* DAQP set up and the pattern checked */
    int restart;            /* reset DAQP's active set at the next solve */
    lmpc_condense_pattern pattern;
    lmpc_condensed_qp qp;   /* points into the arrays below */
    int diagonal[NX_ELIMINATED], t_first[NX_ELIMINATED], t_end[NX_ELIMINATED];
    double T[NX_ELIMINATED * NW], column[NX_ELIMINATED], t[NX_ELIMINATED], g[NX_ELIMINATED];
    double H[NW * NW], f[NW], G[MR * NW], bl[MR], bu[MR];
    double R_inv[NW * NW], v[NW], M[MR * NW], dl[MR], du[MR];
    double identity[NW * NW], zero[NW];  /* the LDP's Hessian and linear term, for DAQP */
    double y[NW], w[NW];
    int sense[MR];
    int equality[MR];       /* the equality rows when the active set was last reset */
    DAQPWorkspace work;
    DAQPProblem problem;
    DAQPSettings settings;
} solver;

/* DAQP allocates its workspace when it is set up, for a problem: set it up once, for the LDP's
 * identity Hessian and zero linear term (which stay) with M = 0 and every row free, so that no
 * solve allocates. */
static int set_up(void) {
    const long long *p = stepmpc_lmpc_casadi_qp_data_sparsity_out(0);
    const long long *a = stepmpc_lmpc_casadi_qp_data_sparsity_out(2);
    int i;
    /* CasADi's compressed pattern: rows, columns, colind[columns + 1], row[nnz]. */
    solver.pattern.n = STEPMPC_LMPC_NZ;
    solver.pattern.nx = NX_ELIMINATED;
    solver.pattern.m = STEPMPC_LMPC_NC;
    solver.pattern.p_colind = p + 2;
    solver.pattern.p_row = p + 2 + STEPMPC_LMPC_NZ + 1;
    solver.pattern.a_colind = a + 2;
    solver.pattern.a_row = a + 2 + STEPMPC_LMPC_NZ + 1;
    solver.qp = (lmpc_condensed_qp){solver.diagonal, solver.t_first, solver.t_end, solver.T, solver.column,
                                    solver.t, solver.g, solver.H, solver.f, solver.G, solver.bl, solver.bu,
                                    solver.R_inv, solver.v, solver.M, solver.dl, solver.du};
    if (lmpc_condense_check(&solver.pattern, &solver.qp) != 0) return -1;
    daqp_default_settings(&solver.settings);
    solver.settings.iter_limit = DAQP_ITERATION_LIMIT;
    solver.work.settings = &solver.settings;
    solver.problem.n = NW;
    solver.problem.m = MR;
    solver.problem.ms = 0;  /* no simple bounds: every row is a row of M */
    solver.problem.H = solver.identity;
    solver.problem.f = solver.zero;
    solver.problem.A = solver.M;
    solver.problem.bupper = solver.du;
    solver.problem.blower = solver.dl;
    solver.problem.sense = solver.sense;
    for (i = 0; i < NW; ++i) solver.identity[i * NW + i] = 1.0;
    for (i = 0; i < MR; ++i) {
        solver.dl[i] = -DAQP_INF;
        solver.du[i] = DAQP_INF;
    }
    if (setup_daqp(&solver.problem, &solver.work, NULL) < 0) {
        solver.work.settings = NULL;  /* ours, not DAQP's to free */
        free_daqp_workspace(&solver.work);
        return -1;
    }
    solver.ready = 1;
    return 0;
}

int stepmpc_lmpc_condensed_init(void) {
    if (!solver.ready && set_up() != 0) return -1;
    solver.restart = 1;
    return 0;
}

/* Whether the equality rows (bl = bu) differ from those of the last reset of the active set. */
static int equalities_changed(void) {
    int i, changed = 0;
    for (i = 0; i < MR; ++i) changed |= (solver.bl[i] == solver.bu[i]) != solver.equality[i];
    return changed;
}

static int map_exitflag(int exitflag) {
    switch (exitflag) {
    case DAQP_EXIT_OPTIMAL: return STEPMPC_LMPC_SOLVED;
    case DAQP_EXIT_OPTIMAL_INEXACT: return STEPMPC_LMPC_SOLVED_INACCURATE;
    case DAQP_EXIT_ITERLIMIT: return STEPMPC_LMPC_MAX_ITER;
    case DAQP_EXIT_INFEASIBLE: return STEPMPC_LMPC_INFEASIBLE;
    case DAQP_EXIT_UNBOUNDED: return STEPMPC_LMPC_DUAL_INFEASIBLE;
    default: return STEPMPC_LMPC_SOLVER_ERROR;  /* cycling, non-convex, refused data */
    }
}

/* 1/2 z'Pz + q'z of the sparse QP (P from its upper triangle), and the largest violation of
 * l <= Az <= u (OSQP's primal residual, infinity norm). */
static void sparse_objective_and_residual(const stepmpc_lmpc_workspace *ws, const double *z, double *objective,
                                          double *residual) {
    const lmpc_condense_pattern *s = &solver.pattern;
    double az[STEPMPC_LMPC_NC], value = 0.0, worst = 0.0;
    long long k;
    int c, r;
    memset(az, 0, sizeof az);
    for (c = 0; c < STEPMPC_LMPC_NZ; ++c) {
        value += ws->q[c] * z[c];
        for (k = s->p_colind[c]; k < s->p_colind[c + 1]; ++k) {
            r = (int)s->p_row[k];
            value += (r == c ? 0.5 : 1.0) * ws->P_x[k] * z[r] * z[c];
        }
        for (k = s->a_colind[c]; k < s->a_colind[c + 1]; ++k) az[s->a_row[k]] += ws->A_x[k] * z[c];
    }
    for (r = 0; r < STEPMPC_LMPC_NC; ++r) {
        double violation = az[r] > ws->u[r] ? az[r] - ws->u[r] : (az[r] < ws->l[r] ? ws->l[r] - az[r] : 0.0);
        if (violation > worst) worst = violation;
    }
    *objective = value;
    *residual = worst;
}

int stepmpc_lmpc_condensed_solve(stepmpc_lmpc_workspace *ws) {
    DAQPResult result;
    double objective;
    int i, flag, status;
    if (!solver.ready) return STEPMPC_LMPC_SOLVER_ERROR;
    if (lmpc_condense(&solver.pattern, ws->P_x, ws->q, ws->A_x, ws->l, ws->u, &solver.qp) != 0 ||
        lmpc_condense_ldp(&solver.pattern, &solver.qp) != 0) {
        solver.restart = 1;
        ws->iterations = 0;
        return STEPMPC_LMPC_SOLVER_ERROR;
    }
    if (solver.restart || equalities_changed()) {
        for (i = 0; i < MR; ++i) {
            solver.equality[i] = solver.bl[i] == solver.bu[i];
            solver.sense[i] = solver.equality[i] ? EQUALITY_SENSE : 0;
        }
        solver.problem.sense = solver.sense;
    } else {
        solver.problem.sense = solver.work.sense;  /* warm: the active set the last solve ended with */
    }
    /* M and the bounds change with the parameters; the identity Hessian and zero term stay. */
    flag = daqp_update_ldp(DAQP_UPDATE_M | DAQP_UPDATE_d | DAQP_UPDATE_sense, &solver.work, &solver.problem);
    if (flag < 0) {  /* refused (bl > bu): nothing was solved */
        status = flag == DAQP_EXIT_INFEASIBLE ? STEPMPC_LMPC_INFEASIBLE : STEPMPC_LMPC_SOLVER_ERROR;
        ws->iterations = 0;
    } else {
        memset(&result, 0, sizeof result);
        result.x = solver.y;
        daqp_solve(&result, &solver.work);
        status = map_exitflag(result.exitflag);
        ws->iterations = result.iter;
    }
    solver.restart = status != STEPMPC_LMPC_SOLVED && status != STEPMPC_LMPC_SOLVED_INACCURATE;
    if (!solver.restart) {
        lmpc_condense_recover(&solver.pattern, &solver.qp, solver.y, solver.w, ws->z);
        sparse_objective_and_residual(ws, ws->z, &objective, &ws->primal_residual);
        ws->objective = objective / STEPMPC_LMPC_COST_SCALE;
    }
    ws->dual_residual = 0.0;  /* DAQP's optimum is exact in the dual: no ADMM residual */
    return status;
}

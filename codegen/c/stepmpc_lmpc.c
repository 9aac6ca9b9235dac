/* stepmpc_lmpc: hand-written API over the CasADi-generated QP data and OSQP's embedded solver.
 * See stepmpc_lmpc.h. Copied verbatim into generated/src by `stepmpc codegen`. */
#define _POSIX_C_SOURCE 199309L
#include "stepmpc_lmpc.h"

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#include "osqp.h"
#include "stepmpc_lmpc_casadi.h"
#include "stepmpc_lmpc_condensed.h"
#include "stepmpc_lmpc_osqp_workspace.h"

#define SOLVER (&stepmpc_lmpc_osqp_solver)

/* The QP's variables are scaled (stepmpc/codegen/scaling.py): physical z = Z_SCALE * QP z. */
static const double Z_SCALE[STEPMPC_LMPC_NZ] = STEPMPC_LMPC_Z_SCALE;

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int stepmpc_lmpc_init(stepmpc_lmpc_workspace *ws) { return stepmpc_lmpc_init_solver(ws, STEPMPC_LMPC_SOLVER_OSQP); }

int stepmpc_lmpc_init_solver(stepmpc_lmpc_workspace *ws, int solver) {
    memset(ws, 0, sizeof *ws);
    ws->status = STEPMPC_LMPC_UNSOLVED;
    ws->solver = solver;
    switch (solver) {
    case STEPMPC_LMPC_SOLVER_OSQP:
        osqp_cold_start(SOLVER);
        /* Adaptive rho changes rho during solves; start every run from the configured one. */
        osqp_update_rho(SOLVER, STEPMPC_LMPC_RHO);
        return 0;
    case STEPMPC_LMPC_SOLVER_CONDENSED_DAQP:
        if (stepmpc_lmpc_condensed_init() == 0) return 0;
        break;
    default:
        break;
    }
    ws->solver = -1;  /* every solve fails with STEPMPC_LMPC_SOLVER_ERROR */
    return -1;
}

/* Finite everywhere; eta 0/1 with at most two steps (eq. (8)); Ts > 0; a usable plane normal
 * (eq. (9)); foot lengths >= 0 (eq. (12)). */
static int parameters_valid(const double *p) {
    int k, steps = 0;
    double n2;
    const double *normal = p + STEPMPC_LMPC_P_PLANE_NORMAL;
    for (k = 0; k < STEPMPC_LMPC_NP; ++k)
        if (!isfinite(p[k])) return 0;
    for (k = 0; k < STEPMPC_LMPC_N; ++k) {
        double e = p[STEPMPC_LMPC_P_ETA + k];
        if (e != 0.0 && e != 1.0) return 0;
        steps += (e == 1.0);
    }
    n2 = normal[0] * normal[0] + normal[1] * normal[1] + normal[2] * normal[2];
    return steps <= 2 && p[STEPMPC_LMPC_P_TS] > 0.0 && normal[2] * normal[2] > 0.25 * n2 && n2 > 0.0 &&
           p[STEPMPC_LMPC_P_FOOT_LENGTHS] >= 0.0 && p[STEPMPC_LMPC_P_FOOT_LENGTHS + 1] >= 0.0;
}

int stepmpc_lmpc_fill(stepmpc_lmpc_workspace *ws) {
    if (!parameters_valid(ws->p)) return STEPMPC_LMPC_INVALID_PARAMETERS;
    ws->casadi_arg[0] = ws->p;
    ws->casadi_res[0] = ws->P_x;
    ws->casadi_res[1] = ws->q;
    ws->casadi_res[2] = ws->A_x;
    ws->casadi_res[3] = ws->l;
    ws->casadi_res[4] = ws->u;
    stepmpc_lmpc_casadi_qp_data(ws->casadi_arg, ws->casadi_res, ws->casadi_iw, ws->casadi_w, 0);
    return 0;
}

static int map_status(OSQPInt status) {
    switch (status) {
    case OSQP_SOLVED: return STEPMPC_LMPC_SOLVED;
    case OSQP_SOLVED_INACCURATE: return STEPMPC_LMPC_SOLVED_INACCURATE;
    case OSQP_MAX_ITER_REACHED: return STEPMPC_LMPC_MAX_ITER;
    case OSQP_PRIMAL_INFEASIBLE:
    case OSQP_PRIMAL_INFEASIBLE_INACCURATE: return STEPMPC_LMPC_INFEASIBLE;
    case OSQP_DUAL_INFEASIBLE:
    case OSQP_DUAL_INFEASIBLE_INACCURATE: return STEPMPC_LMPC_DUAL_INFEASIBLE;
    default: return STEPMPC_LMPC_SOLVER_ERROR;
    }
}

/* The condensed solve of data already filled (t0: when the fill began). */
static int solve_condensed(stepmpc_lmpc_workspace *ws, double t0) {
    double t1 = now_s();
    ws->fill_time_s = t1 - t0;
    ws->status = stepmpc_lmpc_condensed_solve(ws);
    ws->solve_time_s = now_s() - t1;
    if (ws->status == STEPMPC_LMPC_SOLVED || ws->status == STEPMPC_LMPC_SOLVED_INACCURATE)
        memcpy(ws->x_t, ws->p + STEPMPC_LMPC_P_X_T, sizeof ws->x_t);
    return ws->status;
}

int stepmpc_lmpc_solve(stepmpc_lmpc_workspace *ws) {
    double t0 = now_s(), t1;
    OSQPInt err;
    if (ws->solver != STEPMPC_LMPC_SOLVER_OSQP && ws->solver != STEPMPC_LMPC_SOLVER_CONDENSED_DAQP) {
        ws->status = STEPMPC_LMPC_SOLVER_ERROR;
        ws->iterations = 0;
        return ws->status;
    }
    if (stepmpc_lmpc_fill(ws) != 0) {
        ws->status = STEPMPC_LMPC_INVALID_PARAMETERS;
        ws->iterations = 0;
        return ws->status;
    }
    if (ws->solver == STEPMPC_LMPC_SOLVER_CONDENSED_DAQP) return solve_condensed(ws, t0);
    /* P is constant (codegen-time weights) but refreshed with A, so that one refactorisation
     * covers both; the numeric LDL' refactorisation is the dominant fixed cost of a solve. */
    err = osqp_update_data_mat(SOLVER, ws->P_x, OSQP_NULL, STEPMPC_LMPC_NNZ_P, ws->A_x, OSQP_NULL,
                               STEPMPC_LMPC_NNZ_A);
    if (!err) err = osqp_update_data_vec(SOLVER, ws->q, ws->l, ws->u);
    t1 = now_s();
    ws->fill_time_s = t1 - t0;
    if (err) {
        ws->status = STEPMPC_LMPC_SOLVER_ERROR;
        ws->iterations = 0;
        osqp_cold_start(SOLVER);
        return ws->status;
    }
    osqp_solve(SOLVER);
    ws->solve_time_s = now_s() - t1;
    ws->status = map_status(SOLVER->info->status_val);
    ws->iterations = (int)SOLVER->info->iter;
    ws->objective = SOLVER->info->obj_val / STEPMPC_LMPC_COST_SCALE;
    ws->primal_residual = SOLVER->info->prim_res;
    ws->dual_residual = SOLVER->info->dual_res;
    if (ws->status == STEPMPC_LMPC_SOLVED || ws->status == STEPMPC_LMPC_SOLVED_INACCURATE) {
        memcpy(ws->z, SOLVER->solution->x, sizeof ws->z);
        memcpy(ws->x_t, ws->p + STEPMPC_LMPC_P_X_T, sizeof ws->x_t);
    } else if (ws->status != STEPMPC_LMPC_MAX_ITER) {
        /* An infeasible or failed solve leaves a certificate, not an iterate: start the next one
         * cold. (A capped solve's iterate is close to the optimum: it stays the warm start.) */
        osqp_cold_start(SOLVER);
    }
    return ws->status;
}

void stepmpc_lmpc_get_solution(const stepmpc_lmpc_workspace *ws, double *x, double *u, double *step1,
                               double *step2, double *delta_c_1, double *delta_c_2) {
    const double *c_t = ws->x_t + 12;
    const double *dc1 = ws->z + STEPMPC_LMPC_Z_DELTA_C_1;
    const double *dc2 = ws->z + STEPMPC_LMPC_Z_DELTA_C_2;
    int i;
    if (x) {
        memcpy(x, ws->x_t, sizeof ws->x_t);
        for (i = 0; i < STEPMPC_LMPC_N * STEPMPC_LMPC_NX; ++i)
            x[STEPMPC_LMPC_NX + i] = Z_SCALE[STEPMPC_LMPC_Z_X + i] * ws->z[STEPMPC_LMPC_Z_X + i];
    }
    if (u) {
        for (i = 0; i < STEPMPC_LMPC_N * STEPMPC_LMPC_NU; ++i)
            u[i] = Z_SCALE[STEPMPC_LMPC_Z_U + i] * ws->z[STEPMPC_LMPC_Z_U + i];
    }
    for (i = 0; i < 3; ++i) {
        double d1 = Z_SCALE[STEPMPC_LMPC_Z_DELTA_C_1 + i] * dc1[i], d2 = Z_SCALE[STEPMPC_LMPC_Z_DELTA_C_2 + i] * dc2[i];
        if (step1) step1[i] = c_t[i] + d1;
        if (step2) step2[i] = c_t[i] + d2;
        if (delta_c_1) delta_c_1[i] = d1;
        if (delta_c_2) delta_c_2[i] = d2;
    }
}

void stepmpc_lmpc_get_info(const stepmpc_lmpc_workspace *ws, double *info) {
    info[0] = ws->status;
    info[1] = ws->iterations;
    info[2] = ws->objective;
    info[3] = ws->primal_residual;
    info[4] = ws->dual_residual;
    info[5] = ws->fill_time_s;
    info[6] = ws->solve_time_s;
}

long stepmpc_lmpc_offset(int which) {
    static const long offsets[] = {
        offsetof(stepmpc_lmpc_workspace, p), offsetof(stepmpc_lmpc_workspace, P_x),
        offsetof(stepmpc_lmpc_workspace, q), offsetof(stepmpc_lmpc_workspace, A_x),
        offsetof(stepmpc_lmpc_workspace, l), offsetof(stepmpc_lmpc_workspace, u),
        offsetof(stepmpc_lmpc_workspace, z)};
    return (which >= 0 && which < (int)(sizeof offsets / sizeof offsets[0])) ? offsets[which] : -1;
}

int stepmpc_lmpc_dimension(int which) {
    static const int dims[] = {STEPMPC_LMPC_N, STEPMPC_LMPC_NP, STEPMPC_LMPC_NZ, STEPMPC_LMPC_NC,
                               STEPMPC_LMPC_NNZ_P, STEPMPC_LMPC_NNZ_A};
    return (which >= 0 && which < (int)(sizeof dims / sizeof dims[0])) ? dims[which] : -1;
}

unsigned long stepmpc_lmpc_workspace_size(void) { return (unsigned long)sizeof(stepmpc_lmpc_workspace); }

int stepmpc_lmpc_srb_dynamics(stepmpc_lmpc_workspace *ws, const double *x, const double *u, double *xdot) {
    ws->casadi_arg[0] = x;
    ws->casadi_arg[1] = u;
    ws->casadi_res[0] = xdot;
    return stepmpc_lmpc_casadi_srb_dynamics(ws->casadi_arg, ws->casadi_res, ws->casadi_iw, ws->casadi_w, 0);
}

int stepmpc_lmpc_srb_discrete(stepmpc_lmpc_workspace *ws, const double *x, const double *u, double ts,
                              double *A, double *B, double *d) {
    ws->casadi_arg[0] = x;
    ws->casadi_arg[1] = u;
    ws->casadi_arg[2] = &ts;
    ws->casadi_res[0] = A;
    ws->casadi_res[1] = B;
    ws->casadi_res[2] = d;
    return stepmpc_lmpc_casadi_srb_discrete(ws->casadi_arg, ws->casadi_res, ws->casadi_iw, ws->casadi_w, 0);
}

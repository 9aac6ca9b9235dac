/* stepmpc_tsc: hand-written API over the CasADi-generated QP data of the task-space controller and
 * the DAQP solver. See stepmpc_tsc.h. Copied verbatim into generated/src by `stepmpc codegen`. */
#define _POSIX_C_SOURCE 199309L
#include "stepmpc_tsc.h"

#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api.h"    /* DAQP: setup, solve */
#include "utils.h"  /* DAQP: daqp_update_ldp, which replaces the data of a set-up problem */
#include "stepmpc_tsc_casadi.h"

/* DAQP's flags of an equality row: active and immutable (it never leaves the active set). */
#define EQUALITY_SENSE (DAQP_ACTIVE | DAQP_IMMUTABLE)
/* The base orientation is a unit quaternion (the full-body terms' rotation matrix assumes it). */
#define QUATERNION_TOLERANCE 1e-6

static const double TAU_MAX[STEPMPC_TSC_NJ] = STEPMPC_TSC_TAU_MAX;

/* DAQP's objects for one workspace; `work` reads `settings`, and `problem` points into the
 * stepmpc_tsc_workspace's buffers. */
typedef struct {
    DAQPWorkspace work;
    DAQPProblem problem;
    DAQPSettings settings;
} solver;

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int stepmpc_tsc_init(stepmpc_tsc_workspace *ws) {
    solver *s;
    int i;
    memset(ws, 0, sizeof *ws);
    s = calloc(1, sizeof *s);
    if (!s) return -1;
    daqp_default_settings(&s->settings);
    s->settings.primal_tol = STEPMPC_TSC_DAQP_PRIMAL_TOL;
    s->settings.iter_limit = STEPMPC_TSC_DAQP_ITER_LIMIT;
    s->work.settings = &s->settings;
    s->problem.n = STEPMPC_TSC_NZ;
    s->problem.m = STEPMPC_TSC_NC;
    s->problem.ms = 0;  /* no simple bounds: every row is a row of A */
    s->problem.H = ws->P;
    s->problem.f = ws->f;
    s->problem.A = ws->A;
    s->problem.bupper = ws->u;
    s->problem.blower = ws->l;
    s->problem.sense = ws->sense;
    /* DAQP allocates its workspace when it is set up, for a problem: set it up here, once, for
     * a stand-in of the right size (P = I, f = 0, A = 0, every row free), so that no solve
     * allocates; every solve then replaces all of the data and the active set (`restart`). */
    for (i = 0; i < STEPMPC_TSC_NZ; ++i) ws->P[i * STEPMPC_TSC_NZ + i] = 1.0;
    for (i = 0; i < STEPMPC_TSC_NC; ++i) {
        ws->l[i] = -DAQP_INF;
        ws->u[i] = DAQP_INF;
    }
    if (setup_daqp(&s->problem, &s->work, NULL) < 0) {
        s->work.settings = NULL;  /* ours, not DAQP's to free */
        free_daqp_workspace(&s->work);
        free(s);
        return -1;
    }
    memset(ws->P, 0, sizeof ws->P);
    memset(ws->l, 0, sizeof ws->l);
    memset(ws->u, 0, sizeof ws->u);
    ws->solver = s;
    ws->restart = 1;
    ws->status = STEPMPC_TSC_UNSOLVED;
    return 0;
}

void stepmpc_tsc_free(stepmpc_tsc_workspace *ws) {
    solver *s = ws->solver;
    if (!s) return;
    s->work.settings = NULL;  /* ours, not DAQP's to free */
    free_daqp_workspace(&s->work);
    free_daqp_ldp(&s->work);
    free(s);
    ws->solver = NULL;
}

static int inputs_valid(const stepmpc_tsc_workspace *ws) {
    int k;
    double norm2 = 0.0;
    for (k = 0; k < STEPMPC_TSC_NQ; ++k)
        if (!isfinite(ws->q[k])) return 0;
    for (k = 0; k < STEPMPC_TSC_NV; ++k)
        if (!isfinite(ws->v[k])) return 0;
    for (k = 0; k < STEPMPC_TSC_NP; ++k)
        if (!isfinite(ws->p[k])) return 0;
    for (k = 3; k < 7; ++k) norm2 += ws->q[k] * ws->q[k];
    return fabs(norm2 - 1.0) <= QUATERNION_TOLERANCE;
}

int stepmpc_tsc_fill(stepmpc_tsc_workspace *ws) {
    if (!inputs_valid(ws)) return STEPMPC_TSC_INVALID_INPUT;
    ws->casadi_arg[0] = ws->q;
    ws->casadi_arg[1] = ws->v;
    ws->casadi_arg[2] = ws->p;
    ws->casadi_res[0] = ws->P;
    ws->casadi_res[1] = ws->f;
    ws->casadi_res[2] = ws->A;  /* the function's A^T, column-major: A row-major */
    ws->casadi_res[3] = ws->l;
    ws->casadi_res[4] = ws->u;
    ws->casadi_res[5] = ws->tau_map;
    ws->casadi_res[6] = ws->tau_offset;
    stepmpc_tsc_casadi_qp_data(ws->casadi_arg, ws->casadi_res, ws->casadi_iw, ws->casadi_w, 0);
    return 0;
}

/* tau, qdd and the wrenches from ws->z (tau: the actuated rows of eq. (14), clipped). */
static void results_from_z(stepmpc_tsc_workspace *ws) {
    int i, j;
    for (i = 0; i < STEPMPC_TSC_NJ; ++i) {
        double tau = ws->tau_offset[i];
        for (j = 0; j < STEPMPC_TSC_NZ; ++j) tau += ws->tau_map[i + STEPMPC_TSC_NJ * j] * ws->z[j];
        ws->tau[i] = tau > TAU_MAX[i] ? TAU_MAX[i] : (tau < -TAU_MAX[i] ? -TAU_MAX[i] : tau);
    }
    memcpy(ws->qdd, ws->z + STEPMPC_TSC_Z_QDD, sizeof ws->qdd);
    memcpy(ws->wrench, ws->z + STEPMPC_TSC_Z_LEFT_WRENCH, 6 * sizeof(double));
    memcpy(ws->wrench + 6, ws->z + STEPMPC_TSC_Z_RIGHT_WRENCH, 6 * sizeof(double));
}

/* Whether the equality rows (l = u) differ from those of the last reset of the active set. */
static int equalities_changed(stepmpc_tsc_workspace *ws) {
    int i, changed = 0;
    for (i = 0; i < STEPMPC_TSC_NC; ++i) changed |= (ws->l[i] == ws->u[i]) != ws->equality[i];
    return changed;
}

/* Give DAQP the filled QP (every part of it is new each tick: H, A, f and the bounds all depend
 * on the state) with the row flags in s->problem.sense, solve it into ws->z and set ws->exitflag,
 * iterations, restart and status (`solved` on success); z is zero when it did not solve. The
 * caller computes the results from z (results_from_z). */
static int run_daqp(stepmpc_tsc_workspace *ws, solver *s, int solved) {
    DAQPResult result;
    int flag = daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense,
                               &s->work, &s->problem);
    if (flag < 0) {  /* refused (P not positive definite, l > u): nothing was solved */
        ws->exitflag = flag;
    } else {
        memset(&result, 0, sizeof result);
        result.x = ws->z;
        daqp_solve(&result, &s->work);
        ws->exitflag = result.exitflag;
        ws->iterations = result.iter;
    }
    ws->restart = ws->exitflag <= 0;
    ws->status = ws->restart ? STEPMPC_TSC_FAILED : solved;
    if (ws->status != solved) memset(ws->z, 0, sizeof ws->z);
    return ws->status;
}

int stepmpc_tsc_solve(stepmpc_tsc_workspace *ws) {
    solver *s = ws->solver;
    double t0 = now_s(), t1;
    int i;
    memset(ws->z, 0, sizeof ws->z);
    ws->iterations = 0;
    ws->exitflag = 0;
    ws->fill_time_s = ws->solve_time_s = 0.0;
    if (!s) {  /* not initialised, or freed: no solver to run */
        ws->status = STEPMPC_TSC_FAILED;
        results_from_z(ws);
        return ws->status;
    }
    if (stepmpc_tsc_fill(ws) != 0) {
        ws->status = STEPMPC_TSC_INVALID_INPUT;
        results_from_z(ws);
        return ws->status;
    }
    t1 = now_s();
    ws->fill_time_s = t1 - t0;
    if (ws->restart || equalities_changed(ws)) {
        for (i = 0; i < STEPMPC_TSC_NC; ++i) {
            ws->equality[i] = ws->l[i] == ws->u[i];
            ws->sense[i] = ws->equality[i] ? EQUALITY_SENSE : 0;
        }
        s->problem.sense = ws->sense;
    } else {
        s->problem.sense = s->work.sense;  /* warm: the active set the last solve ended with */
    }
    run_daqp(ws, s, STEPMPC_TSC_SOLVED);
    ws->solve_time_s = now_s() - t1;
    results_from_z(ws);
    return ws->status;
}

int stepmpc_tsc_solve_relaxed(stepmpc_tsc_workspace *ws) {
    solver *s = ws->solver;
    double t0 = now_s();
    int i;
    if (!s || ws->status != STEPMPC_TSC_FAILED) {
        ws->status = STEPMPC_TSC_FAILED;
        return ws->status;
    }
    for (i = STEPMPC_TSC_ROWS_TORQUES; i < STEPMPC_TSC_ROWS_TORQUES + STEPMPC_TSC_NROWS_TORQUES; ++i) {
        ws->l[i] = -STEPMPC_TSC_INFINITY;
        ws->u[i] = STEPMPC_TSC_INFINITY;
    }
    for (i = 0; i < STEPMPC_TSC_NC; ++i) {  /* a fresh active set, as after any failed solve */
        ws->equality[i] = ws->l[i] == ws->u[i];
        ws->sense[i] = ws->equality[i] ? EQUALITY_SENSE : 0;
    }
    s->problem.sense = ws->sense;
    memset(ws->z, 0, sizeof ws->z);
    ws->iterations = 0;
    run_daqp(ws, s, STEPMPC_TSC_SOLVED_RELAXED);
    ws->solve_time_s += now_s() - t0;
    results_from_z(ws);
    return ws->status;
}

void stepmpc_tsc_get_info(const stepmpc_tsc_workspace *ws, double *info) {
    info[0] = ws->status;
    info[1] = ws->exitflag;
    info[2] = ws->iterations;
    info[3] = ws->fill_time_s;
    info[4] = ws->solve_time_s;
}

long stepmpc_tsc_offset(int which) {
    static const long offsets[] = {
        offsetof(stepmpc_tsc_workspace, q), offsetof(stepmpc_tsc_workspace, v),
        offsetof(stepmpc_tsc_workspace, p), offsetof(stepmpc_tsc_workspace, P),
        offsetof(stepmpc_tsc_workspace, f), offsetof(stepmpc_tsc_workspace, A),
        offsetof(stepmpc_tsc_workspace, l), offsetof(stepmpc_tsc_workspace, u),
        offsetof(stepmpc_tsc_workspace, tau_map), offsetof(stepmpc_tsc_workspace, tau_offset),
        offsetof(stepmpc_tsc_workspace, z), offsetof(stepmpc_tsc_workspace, tau),
        offsetof(stepmpc_tsc_workspace, qdd), offsetof(stepmpc_tsc_workspace, wrench)};
    return (which >= 0 && which < (int)(sizeof offsets / sizeof offsets[0])) ? offsets[which] : -1;
}

int stepmpc_tsc_dimension(int which) {
    static const int dims[] = {STEPMPC_TSC_NQ, STEPMPC_TSC_NV, STEPMPC_TSC_NJ,
                               STEPMPC_TSC_NP, STEPMPC_TSC_NZ, STEPMPC_TSC_NC};
    return (which >= 0 && which < (int)(sizeof dims / sizeof dims[0])) ? dims[which] : -1;
}

unsigned long stepmpc_tsc_workspace_size(void) { return (unsigned long)sizeof(stepmpc_tsc_workspace); }

const char *stepmpc_tsc_settings_digest(void) { return STEPMPC_TSC_SETTINGS_DIGEST; }

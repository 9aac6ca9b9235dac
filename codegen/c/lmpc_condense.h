/*
 * lmpc_condense: eliminate the states of a sparse MPC QP with its dynamics equalities (condensing),
 * giving a dense QP in the remaining variables, and turn that into a least-distance problem (LDP)
 * for a dual active-set solver such as DAQP. Generic: it reads only the sparsity patterns and the
 * values of the QP, whatever model filled them. Copied verbatim into generated/src by `stepmpc codegen`.
 *
 * The sparse QP, in OSQP's standard form (P upper triangle and A in compressed sparse columns):
 *     minimise    1/2 z'Pz + q'z
 *     subject to  l <= Az <= u,          z = [x; w],  x the first nx variables,
 * whose first nx rows are equalities (l = u = e there) that determine x:
 *     E_x x + E_w w = e,                 E_x (nx x nx) lower triangular, diagonal nonzero
 * (an MPC's dynamics rows x_{k+1} - A_k x_k - B_k u_k = d_k with the stages in order). Then
 *     x = T w + t,   T = -E_x^-1 E_w,   t = E_x^-1 e,
 * and with the other rows r (A_rx, A_rw, l_r, u_r) the condensed QP is
 *     minimise    1/2 w'Hw + f'w
 *     subject to  bl <= G w <= bu,
 *     H = P_ww + T'P_xx T + T'P_xw + P_wx T,
 *     f = q_w + T'(q_x + P_xx t) + P_wx t,
 *     G = A_rx T + A_rw,   bl = l_r - A_rx t,   bu = u_r - A_rx t
 * (a bound at or beyond +-LMPC_CONDENSE_INFINITY stays infinite; the objective's constant is
 * dropped). A stage's input moves only the later states, so T is sparse: each row of T (t_r) is
 * kept with the range of columns it has nonzeros in, and H is summed over P's entries,
 *     T'P_xx T = sum over P_xx's entries (r, c) of p_rc t_r' t_c,
 * each term an outer product over those ranges (row-contiguous multiply-adds).
 *
 * The LDP (lmpc_condense_ldp): with the Cholesky factor H = R'R (R upper triangular) and
 * y = R w + v, v = R^-T f, the condensed QP is
 *     minimise    1/2 |y|^2
 *     subject to  bl + M v <= M y <= bu + M v,     M = G R^-1,
 * and w = R^-1 (y - v) (lmpc_condense_recover). R^-1 is formed explicitly; M then costs one
 * row of R^-1 per nonzero of G.
 *
 * Dense arrays are row-major: H and R^-1 (nw x nw, upper triangles used), G and M (mr x nw, DAQP's
 * layout). Nothing allocates; no globals.
 */
#ifndef LMPC_CONDENSE_H
#define LMPC_CONDENSE_H

#ifdef __cplusplus
extern "C" {
#endif

#define LMPC_CONDENSE_INFINITY 1e30  /* OSQP's and DAQP's "no bound" */

/* The sparse QP's dimensions and sparsity patterns (CSC: colind[n + 1], row[nnz], rows ascending
 * within a column; long long as CasADi's sparsity patterns give them). */
typedef struct {
    int n;                      /* variables of z */
    int nx;                     /* eliminated: the first nx variables, by the first nx rows */
    int m;                      /* rows of A */
    const long long *p_colind;  /* P, upper triangle */
    const long long *p_row;
    const long long *a_colind;  /* A */
    const long long *a_row;
} lmpc_condense_pattern;

/* Caller-provided arrays (nw = n - nx, mr = m - nx). */
typedef struct {
    int *diagonal;        /* nx: index in A's nonzeros of E_x's diagonal entry of each column (set by _check) */
    int *t_first;         /* nx: first column of row r of T with a nonzero (nw if none) */
    int *t_end;           /* nx: one past the last (0 if none) */
    double *T;            /* nx * nw, row-major */
    double *column;       /* nx: work (all zero between calls) */
    double *t;            /* nx */
    double *g;            /* nx: work */
    double *H;            /* nw * nw: upper triangle; lmpc_condense_ldp overwrites it with R */
    double *f;            /* nw */
    double *G;            /* mr * nw */
    double *bl;           /* mr */
    double *bu;           /* mr */
    /* the LDP */
    double *R_inv;        /* nw * nw: upper triangle */
    double *v;            /* nw */
    double *M;            /* mr * nw */
    double *dl;           /* mr */
    double *du;           /* mr */
} lmpc_condensed_qp;

/* Check that the pattern can be condensed (E_x lower triangular with its diagonal in the pattern),
 * record the diagonal's positions in out->diagonal and clear out->column. Returns 0, or -1. */
int lmpc_condense_check(const lmpc_condense_pattern *pattern, lmpc_condensed_qp *out);

/* Condense the QP with values P_x, q, A_x, l, u (in the pattern's order) into out (T, t, H, f, G,
 * bl, bu). Returns 0, or -1 if a row meant to eliminate x is not an equality or a diagonal entry
 * of E_x is zero. */
int lmpc_condense(const lmpc_condense_pattern *pattern, const double *P_x, const double *q, const double *A_x,
                  const double *l, const double *u, lmpc_condensed_qp *out);

/* The LDP of a condensed QP (R_inv, v, M, dl, du; H becomes R). Returns 0, or -1 if H is not
 * positive definite. */
int lmpc_condense_ldp(const lmpc_condense_pattern *pattern, lmpc_condensed_qp *qp);

/* The sparse QP's z = [T w + t; w] for the LDP's solution y, w = R^-1 (y - v); w (nw) is work. */
void lmpc_condense_recover(const lmpc_condense_pattern *pattern, const lmpc_condensed_qp *qp, const double *y,
                           double *w, double *z);

#ifdef __cplusplus
}
#endif

#endif /* LMPC_CONDENSE_H */

/* lmpc_condense: see lmpc_condense.h (the QP's forms and the formulas). Copied verbatim into
 * generated/src by `stepmpc codegen`. */
#include "lmpc_condense.h"

#include <math.h>
#include <string.h>

int lmpc_condense_check(const lmpc_condense_pattern *pattern, lmpc_condensed_qp *out) {
    const int nx = pattern->nx;
    int c;
    if (nx < 0 || nx > pattern->n || nx > pattern->m) return -1;
    for (c = 0; c < nx; ++c) {
        long long k = pattern->a_colind[c], end = pattern->a_colind[c + 1];
        /* Rows ascend: E_x is lower triangular when column c's first entry is its diagonal. */
        if (k == end || pattern->a_row[k] != c) return -1;
        out->diagonal[c] = (int)k;
    }
    memset(out->column, 0, (size_t)nx * sizeof(double));
    return 0;
}

/* v := E_x^-1 v for v zero above row `start`; E_x is the lower-triangular leading block of A
 * (column c's diagonal at A_x[diagonal[c]], the entries below it next; rows >= nx end the block).
 * Zeros of v are skipped. */
static void forward_substitute(const lmpc_condense_pattern *pattern, const lmpc_condensed_qp *qp, const double *A_x,
                               double *v, int start) {
    const int nx = pattern->nx;
    int c;
    for (c = start; c < nx; ++c) {
        long long k = qp->diagonal[c], end = pattern->a_colind[c + 1];
        double value;
        if (v[c] == 0.0) continue;
        value = v[c] / A_x[k];
        v[c] = value;
        for (++k; k < end && pattern->a_row[k] < nx; ++k) v[pattern->a_row[k]] -= A_x[k] * value;
    }
}

/* y[0..n) += a x[0..n): the inner loop of every dense update here (restrict: no aliasing, so the
 * compiler vectorises it; element by element, the result does not depend on how). */
static void axpy(int n, double a, const double *restrict x, double *restrict y) {
    int i;
    for (i = 0; i < n; ++i) y[i] += a * x[i];
}

static double dot(int n, const double *x, const double *y) {
    double sum = 0.0;
    int i;
    for (i = 0; i < n; ++i) sum += x[i] * y[i];
    return sum;
}

/* Upper triangle of H += p a'b for rows a and b of T (entry (i, j >= i) gets p a_i b_j), over
 * their ranges of nonzeros [a_first, a_end) and [b_first, b_end). */
static void add_outer(double *H, int nw, double p, const double *a, int a_first, int a_end, const double *b, int b_first,
                      int b_end) {
    int i;
    for (i = a_first; i < a_end; ++i) {
        const int from = i > b_first ? i : b_first;
        if (a[i] == 0.0 || from >= b_end) continue;
        axpy(b_end - from, p * a[i], b + from, H + (size_t)i * (size_t)nw + (size_t)from);
    }
}

/* Upper triangle of H += p (t_r' t_c + t_c' t_r) (rows r and c of T), or p t_r' t_r if r = c
 * (P_xx's entry (r, c) stands for (c, r) too). */
static void add_rows_product(const lmpc_condensed_qp *qp, int nw, int r, int c, double p) {
    const double *tr = qp->T + (size_t)r * (size_t)nw, *tc = qp->T + (size_t)c * (size_t)nw;
    add_outer(qp->H, nw, p, tr, qp->t_first[r], qp->t_end[r], tc, qp->t_first[c], qp->t_end[c]);
    if (r != c) add_outer(qp->H, nw, p, tc, qp->t_first[c], qp->t_end[c], tr, qp->t_first[r], qp->t_end[r]);
}

int lmpc_condense(const lmpc_condense_pattern *pattern, const double *P_x, const double *q, const double *A_x,
                  const double *l, const double *u, lmpc_condensed_qp *out) {
    const int n = pattern->n, nx = pattern->nx, nw = n - nx, mr = pattern->m - nx;
    const long long *pc = pattern->p_colind, *pr = pattern->p_row, *ac = pattern->a_colind, *ar = pattern->a_row;
    int i, j, c, r;
    long long k;
    for (r = 0; r < nx; ++r)
        if (l[r] != u[r]) return -1;
    for (c = 0; c < nx; ++c)
        if (A_x[out->diagonal[c]] == 0.0) return -1;

    /* t = E_x^-1 e; column j of T = -E_x^-1 (column j of E_w), solved densely, stored in T's rows. */
    memcpy(out->t, l, (size_t)nx * sizeof(double));
    forward_substitute(pattern, out, A_x, out->t, 0);
    memset(out->T, 0, (size_t)nx * (size_t)nw * sizeof(double));
    for (r = 0; r < nx; ++r) {
        out->t_first[r] = nw;
        out->t_end[r] = 0;
    }
    for (j = 0; j < nw; ++j) {
        const long long first = ac[nx + j];
        if (first == ac[nx + j + 1] || ar[first] >= nx) continue;  /* no dynamics entry: T's column is zero */
        for (k = first; k < ac[nx + j + 1] && ar[k] < nx; ++k) out->column[ar[k]] = -A_x[k];
        forward_substitute(pattern, out, A_x, out->column, (int)ar[first]);
        for (r = (int)ar[first]; r < nx; ++r) {
            if (out->column[r] == 0.0) continue;
            out->T[(size_t)r * (size_t)nw + (size_t)j] = out->column[r];
            out->column[r] = 0.0;
            if (j < out->t_first[r]) out->t_first[r] = j;
            out->t_end[r] = j + 1;
        }
    }

    /* H, upper triangle, term by term of P's entries (r, c), r <= c; g = q_x + P_xx t, f = q_w + P_wx t. */
    memset(out->H, 0, (size_t)nw * (size_t)nw * sizeof(double));
    memcpy(out->g, q, (size_t)nx * sizeof(double));
    memcpy(out->f, q + nx, (size_t)nw * sizeof(double));
    for (c = 0; c < n; ++c)
        for (k = pc[c]; k < pc[c + 1]; ++k) {
            const double p = P_x[k];
            r = (int)pr[k];
            if (c < nx) {  /* P_xx: T'P_xx T */
                add_rows_product(out, nw, r, c, p);
                out->g[r] += p * out->t[c];
                if (r != c) out->g[c] += p * out->t[r];
            } else if (r < nx) {  /* P_xw: T'P_xw + P_wx T, entries (i, j) and (j, i), and P_wx t */
                const double *tr = out->T + (size_t)r * (size_t)nw;
                j = c - nx;
                for (i = out->t_first[r]; i < out->t_end[r] && i <= j; ++i) out->H[(size_t)i * (size_t)nw + (size_t)j] += p * tr[i];
                if (out->t_end[r] > j) axpy(out->t_end[r] - j, p, tr + j, out->H + (size_t)j * (size_t)nw + (size_t)j);
                out->f[j] += p * out->t[r];
            } else {  /* P_ww */
                out->H[(size_t)(r - nx) * (size_t)nw + (size_t)(c - nx)] += p;
            }
        }
    /* f += T'g. */
    for (r = 0; r < nx; ++r)
        if (out->t_end[r] > out->t_first[r])
            axpy(out->t_end[r] - out->t_first[r], out->g[r], out->T + (size_t)r * (size_t)nw + (size_t)out->t_first[r],
                 out->f + out->t_first[r]);

    /* G = A_rx T + A_rw; the bounds shifted by A_rx t (bl holds the shift until the end). */
    memset(out->G, 0, (size_t)mr * (size_t)nw * sizeof(double));
    memset(out->bl, 0, (size_t)mr * sizeof(double));
    for (c = 0; c < n; ++c)
        for (k = ac[c]; k < ac[c + 1]; ++k) {
            double *row;
            if (ar[k] < nx) continue;
            row = out->G + (size_t)(ar[k] - nx) * (size_t)nw;
            if (c >= nx) {
                row[c - nx] += A_x[k];
                continue;
            }
            if (out->t_end[c] > out->t_first[c])
                axpy(out->t_end[c] - out->t_first[c], A_x[k], out->T + (size_t)c * (size_t)nw + (size_t)out->t_first[c],
                     row + out->t_first[c]);
            out->bl[ar[k] - nx] += A_x[k] * out->t[c];
        }
    for (i = 0; i < mr; ++i) {
        const double shift = out->bl[i], lower = l[nx + i], upper = u[nx + i];
        out->bl[i] = lower <= -LMPC_CONDENSE_INFINITY ? -LMPC_CONDENSE_INFINITY : lower - shift;
        out->bu[i] = upper >= LMPC_CONDENSE_INFINITY ? LMPC_CONDENSE_INFINITY : upper - shift;
    }
    return 0;
}

int lmpc_condense_ldp(const lmpc_condense_pattern *pattern, lmpc_condensed_qp *qp) {
    const int nw = pattern->n - pattern->nx, mr = pattern->m - pattern->nx;
    double *R = qp->H, *X = qp->R_inv;
    int i, j, k;
    /* H = R'R, right-looking, in place on the upper triangle (row-contiguous updates). */
    for (i = 0; i < nw; ++i) {
        double *ri = R + (size_t)i * (size_t)nw, d = ri[i], inverse;
        if (!(d > 0.0)) return -1;
        d = sqrt(d);
        ri[i] = d;
        inverse = 1.0 / d;
        for (j = i + 1; j < nw; ++j) ri[j] *= inverse;
        for (k = i + 1; k < nw; ++k) {
            double *rk = R + (size_t)k * (size_t)nw;
            const double factor = ri[k];
            if (factor == 0.0) continue;
            axpy(nw - k, -factor, ri + k, rk + k);
        }
    }
    /* R^-1 by rows from the last: X_ii = 1 / R_ii, X_ij = -(sum_{k=i+1..j} R_ik X_kj) / R_ii. */
    for (i = nw - 1; i >= 0; --i) {
        const double *ri = R + (size_t)i * (size_t)nw;
        double *xi = X + (size_t)i * (size_t)nw, inverse = 1.0 / ri[i];
        memset(xi + i, 0, (size_t)(nw - i) * sizeof(double));
        for (k = i + 1; k < nw; ++k)
            if (ri[k] != 0.0) axpy(nw - k, ri[k], X + (size_t)k * (size_t)nw + (size_t)k, xi + k);
        for (j = i + 1; j < nw; ++j) xi[j] *= -inverse;
        xi[i] = inverse;
    }
    /* v = R^-T f: v_j = sum_{i <= j} X_ij f_i. */
    memset(qp->v, 0, (size_t)nw * sizeof(double));
    for (i = 0; i < nw; ++i)
        if (qp->f[i] != 0.0) axpy(nw - i, qp->f[i], X + (size_t)i * (size_t)nw + (size_t)i, qp->v + i);
    /* M = G R^-1, a row of R^-1 per nonzero of G; the bounds shifted by M v. */
    for (i = 0; i < mr; ++i) {
        const double *gi = qp->G + (size_t)i * (size_t)nw;
        double *mi = qp->M + (size_t)i * (size_t)nw, mv;
        memset(mi, 0, (size_t)nw * sizeof(double));
        for (k = 0; k < nw; ++k)
            if (gi[k] != 0.0) axpy(nw - k, gi[k], X + (size_t)k * (size_t)nw + (size_t)k, mi + k);
        mv = dot(nw, mi, qp->v);
        qp->dl[i] = qp->bl[i] <= -LMPC_CONDENSE_INFINITY ? -LMPC_CONDENSE_INFINITY : qp->bl[i] + mv;
        qp->du[i] = qp->bu[i] >= LMPC_CONDENSE_INFINITY ? LMPC_CONDENSE_INFINITY : qp->bu[i] + mv;
    }
    return 0;
}

void lmpc_condense_recover(const lmpc_condense_pattern *pattern, const lmpc_condensed_qp *qp, const double *y,
                           double *w, double *z) {
    const int nx = pattern->nx, nw = pattern->n - nx;
    int i, r;
    for (i = 0; i < nw; ++i) {
        const double *xi = qp->R_inv + (size_t)i * (size_t)nw;
        double sum = 0.0;
        int j;
        for (j = i; j < nw; ++j) sum += xi[j] * (y[j] - qp->v[j]);
        w[i] = sum;
    }
    for (r = 0; r < nx; ++r) {
        const int first = qp->t_first[r];
        z[r] = qp->t[r] + (qp->t_end[r] > first ? dot(qp->t_end[r] - first, qp->T + (size_t)r * (size_t)nw + (size_t)first,
                                                       w + first) : 0.0);
    }
    memcpy(z + nx, w, (size_t)nw * sizeof(double));
}

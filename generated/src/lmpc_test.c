/* lmpc_test: solve a sequence of LMPC problems read from a file; used by the parity tests (native
 * and under qemu-aarch64) and by `stepmpc bench lmpc` (c_loop_us).
 *
 *   lmpc_test PARAMS.bin SOLUTIONS.bin [SOLVER]
 * SOLVER: osqp (the default) or condensed_daqp (stepmpc_lmpc.h's solvers).
 * PARAMS.bin: K problems, each STEPMPC_LMPC_NP doubles (native byte order), solved in order with
 * warm start, as a controller would. SOLUTIONS.bin: per problem, status, iterations, then the
 * NZ doubles of z. Prints one JSON line: problem count and the full-update time per problem
 * (parameters in, fill, solve, solution out), in microseconds. Exit 1 on a usage or I/O error. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "problem_file.h"
#include "stepmpc_lmpc.h"

static stepmpc_lmpc_workspace ws;

int main(int argc, char **argv) {
    FILE *out;
    double *params, *times, *record;
    double x[(STEPMPC_LMPC_N + 1) * STEPMPC_LMPC_NX], u[STEPMPC_LMPC_N * STEPMPC_LMPC_NU], s1[3], s2[3];
    double median_us;
    long k, count;
    int solver = STEPMPC_LMPC_SOLVER_OSQP;
    if (argc == 4 && strcmp(argv[3], "condensed_daqp") == 0) solver = STEPMPC_LMPC_SOLVER_CONDENSED_DAQP;
    else if (argc == 4 && strcmp(argv[3], "osqp") != 0) argc = 0;
    if (argc != 3 && argc != 4) {
        fprintf(stderr, "usage: %s PARAMS.bin SOLUTIONS.bin [osqp|condensed_daqp]\n", argv[0]);
        return 1;
    }
    params = read_problems("lmpc_test", argv[1], STEPMPC_LMPC_NP, &count);
    if (!params) return 1;
    times = malloc((size_t)count * sizeof(double));
    record = malloc((size_t)(2 + STEPMPC_LMPC_NZ) * sizeof(double));
    if (!times || !record) { fprintf(stderr, "lmpc_test: out of memory\n"); return 1; }
    out = fopen(argv[2], "wb");
    if (!out) { fprintf(stderr, "lmpc_test: cannot write %s\n", argv[2]); return 1; }
    if (stepmpc_lmpc_init_solver(&ws, solver) != 0) { fprintf(stderr, "lmpc_test: solver set-up failed\n"); return 1; }
    for (k = 0; k < count; ++k) {
        double t0 = now_us();
        memcpy(ws.p, params + k * STEPMPC_LMPC_NP, sizeof ws.p);
        stepmpc_lmpc_solve(&ws);
        stepmpc_lmpc_get_solution(&ws, x, u, s1, s2, NULL, NULL);
        times[k] = now_us() - t0;
        record[0] = ws.status;
        record[1] = ws.iterations;
        memcpy(record + 2, ws.z, sizeof ws.z);
        fwrite(record, sizeof(double), 2 + STEPMPC_LMPC_NZ, out);
    }
    fclose(out);
    median_us = sorted_median(times, count);
    printf("{\"problems\": %ld, \"median_us\": %.3f, \"p99_us\": %.3f}\n", count, median_us,
           times[(long)(0.99 * (double)(count - 1))]);
    free(params);
    free(times);
    free(record);
    return 0;
}

/* tsc_test: solve a sequence of TSC problems read from a file; used by the parity tests (native and
 * under qemu-aarch64) and for the C-level timing of the generated TSC.
 *
 *   tsc_test PROBLEMS.bin RESULTS.bin
 * PROBLEMS.bin: K problems, each q (STEPMPC_TSC_NQ), v (STEPMPC_TSC_NV) and p (STEPMPC_TSC_NP)
 * doubles (native byte order), solved in order by one workspace, each from the previous one's
 * active set, as a controller would. RESULTS.bin: per problem, status, DAQP exit flag, iterations,
 * then z (NZ) and tau (NJ). Prints one JSON line: the problem count and the time per problem
 * (inputs in, fill, solve, torques out), in microseconds, median and p99, and the fill's and the
 * solver's medians. Exit 1 on a usage, memory or I/O error. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "problem_file.h"
#include "stepmpc_tsc.h"

#define PROBLEM_SIZE (STEPMPC_TSC_NQ + STEPMPC_TSC_NV + STEPMPC_TSC_NP)
#define RECORD_SIZE (3 + STEPMPC_TSC_NZ + STEPMPC_TSC_NJ)

static stepmpc_tsc_workspace ws;

int main(int argc, char **argv) {
    FILE *out;
    double *problems, *times, *fill, *solve, record[RECORD_SIZE], median_us;
    long k, count;
    if (argc != 3) {
        fprintf(stderr, "usage: %s PROBLEMS.bin RESULTS.bin\n", argv[0]);
        return 1;
    }
    problems = read_problems("tsc_test", argv[1], PROBLEM_SIZE, &count);
    if (!problems) return 1;
    times = malloc((size_t)count * sizeof(double));
    fill = malloc((size_t)count * sizeof(double));
    solve = malloc((size_t)count * sizeof(double));
    if (!times || !fill || !solve) { fprintf(stderr, "tsc_test: out of memory\n"); return 1; }
    out = fopen(argv[2], "wb");
    if (!out) { fprintf(stderr, "tsc_test: cannot write %s\n", argv[2]); return 1; }
    if (stepmpc_tsc_init(&ws) != 0) { fprintf(stderr, "tsc_test: out of memory\n"); return 1; }
    for (k = 0; k < count; ++k) {
        const double *problem = problems + k * PROBLEM_SIZE;
        double t0 = now_us();
        memcpy(ws.q, problem, sizeof ws.q);
        memcpy(ws.v, problem + STEPMPC_TSC_NQ, sizeof ws.v);
        memcpy(ws.p, problem + STEPMPC_TSC_NQ + STEPMPC_TSC_NV, sizeof ws.p);
        stepmpc_tsc_solve(&ws);
        memcpy(record + 3 + STEPMPC_TSC_NZ, ws.tau, sizeof ws.tau);
        times[k] = now_us() - t0;
        fill[k] = 1e6 * ws.fill_time_s;
        solve[k] = 1e6 * ws.solve_time_s;
        record[0] = ws.status;
        record[1] = ws.exitflag;
        record[2] = ws.iterations;
        memcpy(record + 3, ws.z, sizeof ws.z);
        fwrite(record, sizeof(double), RECORD_SIZE, out);
    }
    fclose(out);
    stepmpc_tsc_free(&ws);
    median_us = sorted_median(times, count);
    printf("{\"problems\": %ld, \"median_us\": %.3f, \"p99_us\": %.3f, \"fill_median_us\": %.3f, "
           "\"solve_median_us\": %.3f}\n", count, median_us, times[(long)(0.99 * (double)(count - 1))],
           sorted_median(fill, count), sorted_median(solve, count));
    free(problems);
    free(times);
    free(fill);
    free(solve);
    return 0;
}

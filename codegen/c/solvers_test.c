/* solvers_test: both generated solvers in one program, as a robot's controller links them: one LMPC
 * solve and one TSC solve; used by tests/codegen/test_tsc_generated.py.
 *
 *   solvers_test LMPC_PARAMS.bin TSC_PROBLEM.bin
 * LMPC_PARAMS.bin starts with one LMPC parameter vector (STEPMPC_LMPC_NP doubles, native byte
 * order), TSC_PROBLEM.bin with one TSC problem (q, v, p: STEPMPC_TSC_NQ + STEPMPC_TSC_NV +
 * STEPMPC_TSC_NP doubles). Prints one JSON line: the LMPC's status, iterations and first input u_0
 * (N, N m), the TSC's status, DAQP exit flag, iterations and torques tau (N m), every double to
 * 17 significant digits. Exit 1 on a usage, memory or I/O error. */
#include <stdio.h>
#include <string.h>

#include "stepmpc_lmpc.h"
#include "stepmpc_tsc.h"

static stepmpc_lmpc_workspace lmpc;
static stepmpc_tsc_workspace tsc;
static double lmpc_u[STEPMPC_LMPC_N * STEPMPC_LMPC_NU];
static double tsc_problem[STEPMPC_TSC_NQ + STEPMPC_TSC_NV + STEPMPC_TSC_NP];

/* The first `count` doubles of the file at `path`; 0 on success. */
static int read_doubles(const char *path, double *values, size_t count) {
    FILE *in = fopen(path, "rb");
    size_t got;
    if (!in) return 1;
    got = fread(values, sizeof(double), count, in);
    fclose(in);
    return got != count;
}

static void print_array(const char *name, const double *values, int count) {
    int i;
    printf("\"%s\": [", name);
    for (i = 0; i < count; ++i) printf("%s%.17g", i ? ", " : "", values[i]);
    printf("]");
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s LMPC_PARAMS.bin TSC_PROBLEM.bin\n", argv[0]);
        return 1;
    }
    stepmpc_lmpc_init(&lmpc);
    if (read_doubles(argv[1], lmpc.p, STEPMPC_LMPC_NP) != 0) {
        fprintf(stderr, "solvers_test: cannot read %d doubles from %s\n", STEPMPC_LMPC_NP, argv[1]);
        return 1;
    }
    if (read_doubles(argv[2], tsc_problem, sizeof tsc_problem / sizeof tsc_problem[0]) != 0) {
        fprintf(stderr, "solvers_test: cannot read a TSC problem from %s\n", argv[2]);
        return 1;
    }
    if (stepmpc_tsc_init(&tsc) != 0) { fprintf(stderr, "solvers_test: out of memory\n"); return 1; }
    stepmpc_lmpc_solve(&lmpc);
    stepmpc_lmpc_get_solution(&lmpc, NULL, lmpc_u, NULL, NULL, NULL, NULL);
    memcpy(tsc.q, tsc_problem, sizeof tsc.q);
    memcpy(tsc.v, tsc_problem + STEPMPC_TSC_NQ, sizeof tsc.v);
    memcpy(tsc.p, tsc_problem + STEPMPC_TSC_NQ + STEPMPC_TSC_NV, sizeof tsc.p);
    stepmpc_tsc_solve(&tsc);
    printf("{\"lmpc_status\": %d, \"lmpc_iterations\": %d, ", lmpc.status, lmpc.iterations);
    print_array("lmpc_u0", lmpc_u, STEPMPC_LMPC_NU);
    printf(", \"tsc_status\": %d, \"tsc_exitflag\": %d, \"tsc_iterations\": %d, ", tsc.status, tsc.exitflag,
           tsc.iterations);
    print_array("tsc_tau", tsc.tau, STEPMPC_TSC_NJ);
    printf("}\n");
    stepmpc_tsc_free(&tsc);
    return 0;
}

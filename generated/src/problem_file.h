/* problem_file.h: what lmpc_test and tsc_test share: the monotonic clock, sorting timings, and
 * reading a file of fixed-size problems (native-byte-order doubles). Header-only, static. */
#ifndef STEPMPC_PROBLEM_FILE_H
#define STEPMPC_PROBLEM_FILE_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* Microseconds on CLOCK_MONOTONIC (needs _POSIX_C_SOURCE >= 199309L before the first include). */
static double now_us(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e6 * (double)t.tv_sec + 1e-3 * (double)t.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Sorts `values` in place and returns the median. */
static double sorted_median(double *values, long count) {
    qsort(values, (size_t)count, sizeof(double), by_value);
    return values[count / 2];
}

/* The problems of file `path`, each `doubles_per_problem` doubles, as one malloc'd array (the
 * caller frees it), their number in *count; NULL after printing why to stderr as `program: ...`. */
static double *read_problems(const char *program, const char *path, long doubles_per_problem, long *count) {
    FILE *in = fopen(path, "rb");
    long size;
    double *problems;
    if (!in) { fprintf(stderr, "%s: cannot read %s\n", program, path); return NULL; }
    fseek(in, 0, SEEK_END);
    size = ftell(in);
    fseek(in, 0, SEEK_SET);
    if (size <= 0 || size % (long)(doubles_per_problem * (long)sizeof(double)) != 0) {
        fprintf(stderr, "%s: %s holds %ld bytes, not a multiple of %ld doubles\n", program, path, size,
                doubles_per_problem);
        fclose(in);
        return NULL;
    }
    *count = size / (long)(doubles_per_problem * (long)sizeof(double));
    problems = malloc((size_t)size);
    if (!problems || fread(problems, 1, (size_t)size, in) != (size_t)size) {
        fprintf(stderr, "%s: cannot load %s\n", program, path);
        free(problems);
        fclose(in);
        return NULL;
    }
    fclose(in);
    return problems;
}

#endif

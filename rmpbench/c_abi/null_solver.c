/*
 * null_solver.c: the null C solver of rmpbench's bench (`rmpbench bench`, "C ABI: the cost of
 * the call"): x = lb, y = 0, RMPBENCH_SOLVED, no work. Timed beside the null numba kernel
 * in one process, it measures what the C ABI's per-call path costs (the warm start in and
 * the answer out of the guarded buffers, the call through an address known at run time, the
 * checks of the answer).
 */
#include <stdlib.h>

#include "rmpbench_solver.h"

RMPBENCH_DECLARE(rmpbench_null);
RMPBENCH_DEFINE_ABI_VERSION(rmpbench_null);

typedef struct {
    int n, m;
} null_workspace;

void *rmpbench_null_setup(int n, int m, const double *settings, int n_settings) {
    (void)settings;
    (void)n_settings;
    null_workspace *ws = malloc(sizeof(null_workspace));
    if (ws) {
        ws->n = n;
        ws->m = m;
    }
    return ws;
}

int rmpbench_null_solve(void *p, const double *H, const double *c, const double *J,
                        const double *rdot, const double *lb, const double *ub, double *x,
                        double *y, int warm, rmpbench_info *info) {
    const null_workspace *ws = p;
    (void)H, (void)c, (void)J, (void)rdot, (void)ub, (void)warm, (void)info;
    for (int i = 0; i < ws->n; i++) x[i] = lb[i];
    for (int r = 0; r < ws->m; r++) y[r] = 0.0;
    return RMPBENCH_SOLVED;
}

void rmpbench_null_free(void *p) { free(p); }

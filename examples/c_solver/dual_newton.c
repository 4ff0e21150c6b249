/*
 * dual_newton.c: an exact solver of rmpbench's QP class through the C ABI
 * (rmpbench_solver.h), by Newton's method on the m equality multipliers.
 *
 *     minimise 1/2 x'Hx + c'x   subject to   J x = rdot,  lb <= x <= ub,   H diagonal > 0
 *
 * For multipliers y (rmpbench's sign: H x + c = J'y + p_lower - p_upper) the Lagrangian
 * minimised over the box is separable, with minimiser
 *
 *     x(y) = clip(z(y), lb, ub),   z(y) = H^-1 (J'y - c),
 *
 * and the dual function g(y) = min over the box of 1/2 x'Hx + c'x - y'(J x - rdot) is concave
 * and piecewise quadratic with gradient -F(y), F(y) = J x(y) - rdot. The QP's optimum is
 * x(y*) for any y* with F(y*) = 0: the bounds hold by the clip, and the bound multipliers
 * h_i (x_i - z_i) have the sign of the bound x_i sits on and vanish where x_i is free
 * (complementarity holds by construction). Newton's method on F uses the generalised
 * Jacobian J D H^-1 J' with D the free set (lb < z_i < ub):
 *
 *     (J D H^-1 J') delta = -F(y),    y <- y + t delta,
 *
 * with t = 1 unless the Armijo test on g asks for less (g is concave and delta an ascent
 * direction, so the method never cycles). Where the free set is right, F is affine and one
 * step lands on the answer to rounding; the method stops when the free set repeats and F
 * vanishes to rounding. For m = 3 (a position task, the RMP scheme's) the system is summed
 * in scalars and solved by its adjugate, as dual-newton's numba kernel does (the same
 * answers, to rounding; twice as fast as the general Cholesky). A singular system (fewer
 * free variables than rows, or J rank
 * deficient on them) is regularised by a small multiple of I. A QP with no feasible point
 * is proved infeasible by a Farkas certificate w (w'rdot > max over the box of w'J x),
 * taken from the direction in which y runs off. A warm start is the y given (the last
 * answer); the workspace keeps buffers and the last H it took (with its inverse
 * diagonal: an H equal to it is not inverted again). A non-diagonal H is refused
 * (RMPBENCH_UNSUPPORTED).
 *
 * Settings (in this order, exported as dual_newton_settings): max_iter, the Newton steps
 * allowed (default 100); own_clock, 1 to time each solve into info->solve_time with
 * clock_gettime (two calls, some 40 ns), 0 (the default) to leave it NaN: rmpbench times
 * every solve itself.
 * info->code: one of the DN_* codes below; info->iterations: the Newton steps taken.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "rmpbench_solver.h"

RMPBENCH_DECLARE(dual_newton);
RMPBENCH_DEFINE_ABI_VERSION(dual_newton);
extern const char dual_newton_name[];
const char dual_newton_name[] = "dual-newton-c";
extern const rmpbench_setting dual_newton_settings[];
const rmpbench_setting dual_newton_settings[] = {{"max_iter", 100}, {"own_clock", 0}, {NULL, 0}};

/* info->code: how the solve ended. */
enum {
    DN_CONVERGED = 0,    /* the free set repeated and F vanished to rounding          */
    DN_STAGNATED = 1,    /* the free set repeated and F stopped shrinking (rounding)  */
    DN_MAX_ITER = 2,     /* max_iter Newton steps without convergence                 */
    DN_CERTIFIED = 3,    /* infeasible: a Farkas certificate was found                */
    DN_CROSSED = 4,      /* infeasible: lb > ub for some variable                     */
    DN_NOT_DIAGONAL = 5, /* H has an off-diagonal entry: refused                      */
    DN_NOT_PD = 6,       /* a diagonal entry of H is not positive                     */
    DN_LINE_SEARCH = 7   /* no step increased the dual function                       */
};

#define DEFAULT_MAX_ITER 100
#define DEFAULT_OWN_CLOCK 0
#define ARMIJO 1e-4
#define HALVINGS 60

typedef struct {
    int n, m, max_iter, own_clock;
    double gsize; /* the size of the terms of the last g(y) computed (for its rounding) */
    int have_H;   /* 1: Hc holds the last H accepted, and h, hinv are its diagonal's    */
    double *Hc, *h, *hinv, *x, *xt, *F, *Ft, *Fs, *Fst, *d, *yt, *M, *w;
    double *xs; /* the size of what each x_i of the last x(y) is computed from */
    unsigned char *free_set, *free_t;
} workspace;

static double now_seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void *dual_newton_setup(int n, int m, const double *settings, int n_settings) {
    if (n < 1 || m < 0) return NULL;
    workspace *ws = calloc(1, sizeof(workspace));
    if (!ws) return NULL;
    ws->n = n;
    ws->m = m;
    ws->max_iter = n_settings > 0 ? (int)settings[0] : DEFAULT_MAX_ITER;
    ws->own_clock = n_settings > 1 ? settings[1] != 0.0 : DEFAULT_OWN_CLOCK;
    size_t nn = (size_t)n, mm = (size_t)(m > 0 ? m : 1);
    ws->Hc = malloc(nn * nn * sizeof(double));
    ws->h = malloc(nn * sizeof(double));
    ws->hinv = malloc(nn * sizeof(double));
    ws->x = malloc(nn * sizeof(double));
    ws->xt = malloc(nn * sizeof(double));
    ws->xs = malloc(nn * sizeof(double));
    ws->F = malloc(mm * sizeof(double));
    ws->Ft = malloc(mm * sizeof(double));
    ws->Fs = malloc(mm * sizeof(double));
    ws->Fst = malloc(mm * sizeof(double));
    ws->d = malloc(mm * sizeof(double));
    ws->yt = malloc(mm * sizeof(double));
    ws->w = malloc(mm * sizeof(double));
    ws->M = malloc(mm * mm * sizeof(double));
    ws->free_set = malloc(nn);
    ws->free_t = malloc(nn);
    if (ws->max_iter < 1 || !ws->Hc || !ws->h || !ws->hinv || !ws->x || !ws->xt || !ws->xs || !ws->F || !ws->Ft || !ws->Fs || !ws->Fst || !ws->d ||
        !ws->yt || !ws->w || !ws->M || !ws->free_set || !ws->free_t) {
        dual_newton_free(ws);
        return NULL;
    }
    return ws;
}

void dual_newton_free(void *p) {
    workspace *ws = p;
    if (!ws) return;
    free(ws->Hc);
    free(ws->h);
    free(ws->hinv);
    free(ws->x);
    free(ws->xt);
    free(ws->xs);
    free(ws->F);
    free(ws->Ft);
    free(ws->Fs);
    free(ws->Fst);
    free(ws->d);
    free(ws->yt);
    free(ws->w);
    free(ws->M);
    free(ws->free_set);
    free(ws->free_t);
    free(ws);
}

/* x = clip(H^-1 (J'y - c), lb, ub), its free set, F = J x - rdot and the size of what each
 * row is computed from, Fs = |rdot| + sum_i |J_ri| xs_i with xs_i = |x_i| at a bound and
 * (|c_i| + sum_r |J_ri y_r|) / h_i for a free x_i (dual-newton's `evaluate`: near a zero
 * optimum x is a difference of much larger terms); returns g(y) (the size of its terms
 * into ws->gsize). */
static double primal(workspace *ws, const double *c, const double *J, const double *rdot,
                     const double *lb, const double *ub, const double *y, double *x,
                     unsigned char *free_set, double *F, double *Fs) {
    int n = ws->n, m = ws->m;
    double g = 0.0, size = 0.0;
    for (int i = 0; i < n; i++) {
        double s = -c[i], terms = fabs(c[i]);
        for (int r = 0; r < m; r++) {
            double p = J[r * n + i] * y[r];
            s += p;
            terms += fabs(p);
        }
        double z = ws->hinv[i] * s;
        free_set[i] = (unsigned char)(z > lb[i] && z < ub[i]);
        x[i] = z < lb[i] ? lb[i] : (z > ub[i] ? ub[i] : z);
        /* a free x_i is a difference of terms this large; one at a bound is exact */
        ws->xs[i] = free_set[i] ? ws->hinv[i] * terms : fabs(x[i]);
        double q = 0.5 * ws->h[i] * x[i] * x[i];
        g += q + c[i] * x[i];
        size += q + fabs(c[i] * x[i]);
    }
    for (int r = 0; r < m; r++) {
        double s = -rdot[r], size_r = fabs(rdot[r]);
        for (int i = 0; i < n; i++) {
            s += J[r * n + i] * x[i];
            size_r += fabs(J[r * n + i]) * ws->xs[i];
        }
        F[r] = s;
        Fs[r] = size_r;
        g -= y[r] * s;
        size += fabs(y[r] * s) + fabs(y[r] * rdot[r]);
    }
    ws->gsize = size;
    return g;
}

/* Whether every |F_r| is within `factor` roundings of its row's size Fs_r. */
static int vanished(const workspace *ws, double factor) {
    for (int r = 0; r < ws->m; r++)
        if (fabs(ws->F[r]) > factor * DBL_EPSILON * ws->Fs[r]) return 0;
    return 1;
}

static double max_abs(const double *v, int k) {
    double a = 0.0;
    for (int i = 0; i < k; i++) a = fmax(a, fabs(v[i]));
    return a;
}

/* Whether w proves the QP infeasible: w'rdot > max over the box of w'J x, by more than
 * rounding (the box maximum is a sum of max(lb_i a_i, ub_i a_i), a = J'w). */
static int certifies(const workspace *ws, const double *J, const double *rdot, const double *lb,
                     const double *ub, const double *w) {
    int n = ws->n, m = ws->m;
    double gap = 0.0, size = 0.0;
    for (int r = 0; r < m; r++) {
        gap += w[r] * rdot[r];
        size += fabs(w[r] * rdot[r]);
    }
    for (int i = 0; i < n; i++) {
        double a = 0.0;
        for (int r = 0; r < m; r++) a += J[r * n + i] * w[r];
        double top = fmax(lb[i] * a, ub[i] * a);
        if (isinf(top)) return 0;
        gap -= top;
        size += fabs(top);
    }
    return gap > 1e3 * DBL_EPSILON * size && gap > 0.0;
}

/* For m = 3 (a position task): d = -M^-1 F with M = J D H^-1 J' summed in scalars over the
 * free variables and inverted by its adjugate (one division, no square root); 0, d
 * untouched, when M is singular to 1e-12 (det M <= 1e-12 M00 M11 M22, Hadamard), and then
 * the general path regularises it. */
static int newton_step3(workspace *ws, const double *J) {
    int n = ws->n;
    const double *J0 = J, *J1 = J + n, *J2 = J + 2 * n;
    double m00 = 0.0, m10 = 0.0, m11 = 0.0, m20 = 0.0, m21 = 0.0, m22 = 0.0;
    for (int i = 0; i < n; i++) {
        if (!ws->free_set[i]) continue;
        double d = ws->hinv[i], j0 = J0[i], j1 = J1[i], j2 = J2[i];
        double d0 = d * j0, d1 = d * j1, d2 = d * j2;
        m00 += d0 * j0;
        m10 += d1 * j0;
        m11 += d1 * j1;
        m20 += d2 * j0;
        m21 += d2 * j1;
        m22 += d2 * j2;
    }
    double c00 = m11 * m22 - m21 * m21, c01 = m20 * m21 - m10 * m22;
    double c02 = m10 * m21 - m20 * m11;
    double det = m00 * c00 + m10 * c01 + m20 * c02;
    if (!(m00 > 0.0 && m11 > 0.0 && m22 > 0.0 && det > 1e-12 * (m00 * m11 * m22))) return 0;
    double c11 = m00 * m22 - m20 * m20, c12 = m10 * m20 - m00 * m21, c22 = m00 * m11 - m10 * m10;
    double s = -1.0 / det, f0 = ws->F[0], f1 = ws->F[1], f2 = ws->F[2];
    ws->d[0] = s * (c00 * f0 + c01 * f1 + c02 * f2);
    ws->d[1] = s * (c01 * f0 + c11 * f1 + c12 * f2);
    ws->d[2] = s * (c02 * f0 + c12 * f1 + c22 * f2);
    return 1;
}

/* d solving (J D H^-1 J' + mu I) d = -F by Cholesky, mu = 0 unless the system is singular
 * (a pivot below 1e-12 of the largest diagonal of J H^-1 J'): then mu = 1e-10 of it. */
static void newton_step(workspace *ws, const double *J) {
    int n = ws->n, m = ws->m;
    if (m == 3 && newton_step3(ws, J)) return;
    double *M = ws->M, scale = 0.0;
    for (int r = 0; r < m; r++) {
        double s = 0.0;
        for (int i = 0; i < n; i++) s += J[r * n + i] * J[r * n + i] * ws->hinv[i];
        scale = fmax(scale, s);
    }
    if (scale == 0.0) scale = 1.0;
    for (double mu = 0.0;; mu = 1e-10 * scale) {
        for (int r = 0; r < m; r++)
            for (int s = 0; s <= r; s++) {
                double v = r == s ? mu : 0.0;
                for (int i = 0; i < n; i++)
                    if (ws->free_set[i]) v += J[r * n + i] * J[s * n + i] * ws->hinv[i];
                M[r * m + s] = v;
            }
        int ok = 1;
        for (int j = 0; j < m && ok; j++) { /* M = L L' in the lower triangle */
            double p = M[j * m + j];
            for (int k = 0; k < j; k++) p -= M[j * m + k] * M[j * m + k];
            if (!(p > 1e-12 * scale) && mu == 0.0) ok = 0;
            else {
                p = sqrt(fmax(p, DBL_MIN));
                M[j * m + j] = p;
                for (int r = j + 1; r < m; r++) {
                    double v = M[r * m + j];
                    for (int k = 0; k < j; k++) v -= M[r * m + k] * M[j * m + k];
                    M[r * m + j] = v / p;
                }
            }
        }
        if (ok) break;
    }
    for (int r = 0; r < m; r++) { /* L u = -F, then L' d = u */
        double v = -ws->F[r];
        for (int k = 0; k < r; k++) v -= M[r * m + k] * ws->d[k];
        ws->d[r] = v / M[r * m + r];
    }
    for (int r = m - 1; r >= 0; r--) {
        double v = ws->d[r];
        for (int k = r + 1; k < m; k++) v -= M[k * m + r] * ws->d[k];
        ws->d[r] = v / M[r * m + r];
    }
}

/* H diagonal with positive entries: its inverse into hinv; else the DN_* code refusing it.
 * H is checked at every call: bit for bit the H last accepted (one memcmp; the RMP
 * scheme's H = I at every step) keeps h and hinv, any other is checked and inverted. */
static int take_hessian(workspace *ws, const double *H) {
    int n = ws->n;
    size_t bytes = (size_t)n * (size_t)n * sizeof(double);
    if (ws->have_H && memcmp(H, ws->Hc, bytes) == 0) return DN_CONVERGED;
    ws->have_H = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            if (i != j && H[i * n + j] != 0.0) return DN_NOT_DIAGONAL;
    for (int i = 0; i < n; i++) {
        if (!(H[i * n + i] > 0.0) || isinf(H[i * n + i])) return DN_NOT_PD;
        ws->h[i] = H[i * n + i];
        ws->hinv[i] = 1.0 / H[i * n + i];
    }
    memcpy(ws->Hc, H, bytes);
    ws->have_H = 1;
    return DN_CONVERGED;
}

/* Swap the trial point (xt, Ft, free_t) in as the current one. */
static void accept(workspace *ws) {
    double *t = ws->x; ws->x = ws->xt; ws->xt = t;
    t = ws->F; ws->F = ws->Ft; ws->Ft = t;
    t = ws->Fs; ws->Fs = ws->Fst; ws->Fst = t;
    unsigned char *f = ws->free_set; ws->free_set = ws->free_t; ws->free_t = f;
}

/* Newton on F from y (updated in place); the DN_* code of how it ended, *steps taken. */
static int iterate(workspace *ws, const double *c, const double *J, const double *rdot,
                   const double *lb, const double *ub, double *y, int *steps) {
    int n = ws->n, m = ws->m;
    /* F at the floor of its own rounding, (n + m + 2) u relative to its terms (u = eps / 2):
     * nothing a step could improve, whatever the free set (dual-newton's rounding_floor) */
    double floor = 0.5 * (double)(n + m + 2);
    double g = primal(ws, c, J, rdot, lb, ub, y, ws->x, ws->free_set, ws->F, ws->Fs);
    *steps = 0;
    if (vanished(ws, floor)) return DN_CONVERGED;
    for (*steps = 1; *steps <= ws->max_iter; ++*steps) {
        newton_step(ws, J);
        double slope = 0.0; /* g's derivative along d: -F'd >= 0 */
        for (int r = 0; r < m; r++) slope -= ws->F[r] * ws->d[r];
        double t = 1.0, gt = 0.0, slack = 64.0 * DBL_EPSILON * ws->gsize;
        int h = 0;
        for (; h < HALVINGS; h++, t *= 0.5) {
            for (int r = 0; r < m; r++) ws->yt[r] = y[r] + t * ws->d[r];
            gt = primal(ws, c, J, rdot, lb, ub, ws->yt, ws->xt, ws->free_t, ws->Ft, ws->Fst);
            if (gt >= g + ARMIJO * t * slope - slack) break;
        }
        if (h == HALVINGS) return DN_LINE_SEARCH;
        int same = memcmp(ws->free_set, ws->free_t, (size_t)n) == 0;
        double before = max_abs(ws->F, m);
        memcpy(y, ws->yt, (size_t)m * sizeof(double));
        accept(ws);
        g = gt;
        if (vanished(ws, floor) || (same && vanished(ws, 256.0))) return DN_CONVERGED;
        if (same && max_abs(ws->F, m) > 0.5 * before) {
            for (int r = 0; r < m; r++) ws->w[r] = -ws->F[r];
            if (certifies(ws, J, rdot, lb, ub, ws->w) || certifies(ws, J, rdot, lb, ub, y))
                return DN_CERTIFIED;
            if (vanished(ws, 1e6)) return DN_STAGNATED;
        }
    }
    *steps = ws->max_iter;
    return certifies(ws, J, rdot, lb, ub, y) ? DN_CERTIFIED : DN_MAX_ITER;
}

int dual_newton_solve(void *p, const double *H, const double *c, const double *J,
                      const double *rdot, const double *lb, const double *ub, double *x,
                      double *y, int warm, rmpbench_info *info) {
    workspace *ws = p;
    double start = ws->own_clock ? now_seconds() : 0.0;
    int n = ws->n, m = ws->m, steps = 0, status;
    int code = take_hessian(ws, H);
    for (int i = 0; i < n && code == DN_CONVERGED; i++)
        if (lb[i] > ub[i]) code = DN_CROSSED;
    if (code == DN_CONVERGED) {
        if (!warm) memset(y, 0, (size_t)m * sizeof(double));
        code = iterate(ws, c, J, rdot, lb, ub, y, &steps);
    }
    switch (code) {
    case DN_CONVERGED:
    case DN_STAGNATED: status = RMPBENCH_SOLVED; break;
    case DN_MAX_ITER: status = RMPBENCH_MAX_ITER; break;
    case DN_CERTIFIED:
    case DN_CROSSED: status = RMPBENCH_INFEASIBLE; break;
    case DN_NOT_DIAGONAL: status = RMPBENCH_UNSUPPORTED; break;
    default: status = RMPBENCH_FAILED;
    }
    if (status == RMPBENCH_SOLVED) {
        memcpy(x, ws->x, (size_t)n * sizeof(double));
        info->residual = max_abs(ws->F, m);
    }
    info->iterations = steps;
    info->code = code;
    if (ws->own_clock) info->solve_time = now_seconds() - start;
    return status;
}

/*
 * rmpbench_solver.h: the C ABI through which a QP solver enters rmpbench's compiled tier.
 *
 * rmpbench calls the solver from compiled code (no Python per solve), in the same closed
 * loop, subproblem stream and bench as its built-in solvers, so its times are like for like.
 * This header is the whole contract; `rmpbench list abi` prints it and
 * `rmpbench.c_abi_header()` gives its path.
 *
 * THE PROBLEM (one control step of repetitive motion planning, paper eqs. (9)-(13)):
 *
 *     minimise    1/2 x'Hx + c'x
 *     subject to  J x = rdot,   lb <= x <= ub
 *
 * with x in R^n (joint velocities [rad/s]), J an m-by-n matrix (m <= n), H symmetric
 * positive definite (the identity in the RMP scheme; other test families use a diagonal or
 * a dense H). Matrices are row-major (C order) arrays of doubles: H[i*n + j], J[r*n + j].
 * m may be 0 (the differential-IK "cost form": H = J'WJ + damping I, no equality rows), and
 * H may then differ from one call to the next: a workspace that keeps a factor of H must
 * check H at every call.
 *
 * THE FUNCTIONS, with PREFIX a C identifier of the author's choice (e.g. mysolver_setup):
 *
 *   void *PREFIX_setup(int n, int m, const double *settings, int n_settings);
 *       A workspace for problems of n variables and m equality rows, or NULL when it cannot
 *       make one (NULL is an error rmpbench reports; it never calls solve on it). Called
 *       from Python, once per (n, m, settings, warm) before a run; allocate everything here.
 *       settings: n_settings doubles, in the order of the settings spec the solver was
 *       registered with (rmpbench.register_c_solver(..., settings_spec={name: default}),
 *       else the library's own PREFIX_settings, below), each the preset's value, the
 *       command line's (c:PATH?NAME=VALUE) or the default; n_settings is 0 without a spec.
 *       A solver uses its own defaults for what it is not given.
 *       WORKSPACES RUN CONCURRENTLY: rmpbench may set up several workspaces of one library
 *       in one process and solve on them at the same time from different threads (the
 *       batch runs one workspace per thread). Keep every piece of state in the workspace:
 *       no global or static variable that solve writes.
 *
 *   int PREFIX_solve(void *ws, const double *H, const double *c, const double *J,
 *                    const double *rdot, const double *lb, const double *ub,
 *                    double *x, double *y, int warm, rmpbench_info *info);
 *       Solve one problem; returns a status code (below). Called from compiled code, once
 *       per control step: it should not allocate, print or block.
 *       H (n*n), c (n), J (m*n), rdot (m), lb (n), ub (n): the problem, READ ONLY. They
 *           are rmpbench's own arrays, handed over without a copy (so a call costs what a
 *           built-in solver's does), and valid for this call only: a solver must not keep
 *           the pointers between calls (the next call's problem may lie elsewhere, and the
 *           arrays may be freed). Where the run's H is I at every step (the RMP scheme), H
 *           is an identity of this workspace's own. rmpbench gives each solver arrays no
 *           other solver and no caller reads (a private copy of the subproblem stream, the
 *           closed loop's own buffer, a copy of a QP given to solve_qp): a solver that
 *           writes into them anyway changes only its own later problems, and gains
 *           nothing, since every answer is judged on rmpbench's own copy of the problem.
 *       x (n), y (m): on entry, when warm != 0, the starting point rmpbench has (the last
 *           answer of this workspace's sequence, zero at the first solve); on return with
 *           RMPBENCH_SOLVED, the answer: x* and the equality multipliers y in rmpbench's
 *           sign,  H x + c = J' y + p_lower - p_upper  with p_lower, p_upper >= 0 the
 *           multipliers of the bounds (paper eq. (15)); in the convention of
 *           H x + c + J' lambda = 0 (OSQP, DAQP, qpsolvers), y = -lambda.
 *       warm: 1 means the solver may use whatever its workspace kept from its previous
 *           solves (a working set, a factorisation, iterates: the workspace is the solver's
 *           and keeps what it wants between calls) and the x, y given; 0 means a cold solve:
 *           the answer must not depend on earlier solves nor on x, y on entry. A workspace
 *           is used for one sequence at a time (never by two threads at once).
 *       info: rmpbench fills it with iterations = -1, code = 0, solve_time = residual = NaN
 *           before the call; the solver writes what it knows. ITERATIONS is the count of
 *           the method's main steps in this solve (Newton steps, active-set changes, ADMM
 *           iterations: whatever the method repeats until it stops; 0 when the warm start
 *           was already the answer), -1 when it has none; rmpbench reports its mean per
 *           QP beside the times and never ranks by it, so say in your documentation what
 *           one iteration is.
 *
 *   void PREFIX_free(void *ws);
 *       Free a workspace (called once, when rmpbench no longer needs it).
 *
 *   const int PREFIX_abi_version;
 *       = RMPBENCH_ABI_VERSION of this header: rmpbench refuses a library of another ABI
 *       version (and one without these four symbols), with the reason, at registration.
 *
 *   const char PREFIX_name[];   (optional)
 *       The name rmpbench registers the solver under when none is given (`--solvers
 *       c:PATH[:PREFIX]`); PREFIX itself without it.
 *
 *   const rmpbench_setting PREFIX_settings[];   (optional)
 *       The settings PREFIX_setup takes, in its order, with their defaults, ended by an
 *       entry whose name is NULL (at most 64 entries before it), e.g.
 *           const rmpbench_setting mysolver_settings[] = {
 *               {"max_iter", 100}, {"tol", 1e-10}, {NULL, 0}};
 *       Names are C identifiers, each once; defaults are finite. rmpbench takes the list
 *       as the solver's settings spec when it is registered without one, so that a preset's
 *       [backends.NAME] table and the command line set them by name:
 *           rmpbench run --solvers 'c:./libmysolver.so?max_iter=50&tol=1e-12'
 *       (an unknown name is refused, naming the solver's settings). A malformed list
 *       refuses the library, with the entry and why.
 *
 * WHAT RMPBENCH CHECKS (a solver never makes it record a wrong "solved"):
 *   - setup returned a non-NULL workspace;
 *   - after each solve: the status code is one of those below; with RMPBENCH_SOLVED, every
 *     x and y is finite and lb - tol <= x <= ub + tol (tol: the bound_tol of the
 *     registration, 1e-6 by default, in the units of x; a solver whose iterates only
 *     approach the box projects x onto it before returning; lb and ub as the solver was
 *     given them, and the checks below judge x again on rmpbench's own copy of the
 *     problem); nothing was written before
 *     x[0] or y[0] nor past x[n-1] or y[m-1] (canaries on both sides of x and y, checked
 *     after every call). A violation turns the solve into FAILED, with the reason in the
 *     message;
 *   - the answers of the subproblem stream and of cross-validation go through rmpbench's
 *     scaled KKT check, as every solver's do: a "solved" that is not optimal to the
 *     preset's kkt_tol is recorded INACCURATE, an infeasible point FAILED, an
 *     "infeasible" that a linear program disproves FAILED;
 *   - the closed loop checks its answers too: after the loop, every step the solver
 *     called solved is checked (feasibility and the scaled KKT conditions of that step's
 *     QP, rebuilt from the recorded joint angles), and a step that fails the check is
 *     relabelled, with the reason in the loop's message;
 *   - the message of a refused or unsolved answer names the code returned, the solver's
 *     own info.code, its iterations and the check that refused it, in every tier (the
 *     compiled loop and stream keep the first such solve's).
 *
 * Everything is plain C (int is 32 bits, pointers and doubles 64: an LP64 target such as
 * x86-64 or AArch64 Linux); build a shared library, e.g.
 *     gcc -O2 -fPIC -shared -I"$(python -c 'import rmpbench, os;
 *         print(os.path.dirname(rmpbench.c_abi_header()))')" -o libmysolver.so mysolver.c
 * and run it with  rmpbench run --solvers c:./libmysolver.so:mysolver,daqp-compiled,E47
 * (see examples/c_solver/ in rmpbench's repository: a complete, exact solver).
 */
#ifndef RMPBENCH_SOLVER_H
#define RMPBENCH_SOLVER_H

#ifdef __cplusplus
extern "C" {
#endif

/* The ABI version of this header. */
#define RMPBENCH_ABI_VERSION 1

/* Status codes returned by PREFIX_solve, and what rmpbench records for each
 * (rmpbench.status.Status). */
enum rmpbench_status {
    RMPBENCH_SOLVED = 0,      /* an optimum to the solver's tolerance: SOLVED           */
    RMPBENCH_MAX_ITER = 1,    /* the iteration or time budget ran out: MAX_ITER         */
    RMPBENCH_INFEASIBLE = 2,  /* no x satisfies J x = rdot, lb <= x <= ub: INFEASIBLE   */
    RMPBENCH_SINGULAR = 3,    /* J (or J H^-1 J') rank-deficient for the method: SINGULAR */
    RMPBENCH_FAILED = 4,      /* a breakdown or an error: FAILED                        */
    RMPBENCH_INACCURATE = 5,  /* stopped at a point known to be inaccurate: INACCURATE  */
    RMPBENCH_UNSUPPORTED = 7  /* the solver does not take this problem (e.g. a
                                 non-diagonal H for a diagonal-only method):
                                 NOT_APPLICABLE ("n/a", never charged as a failure)     */
};

/* What a solve reports besides its status (24 bytes: two ints, then two doubles). */
typedef struct rmpbench_info {
    int iterations;    /* iterations of this solve, -1 when unknown                   */
    int code;          /* the solver's own status or exit code, shown in messages    */
    double solve_time; /* [s] the solver's own time of this solve, NaN when it has none */
    double residual;   /* the solver's own residual of its answer, NaN when none      */
} rmpbench_info;

/* One entry of PREFIX_settings (optional): a setting's name and its default. */
typedef struct rmpbench_setting {
    const char *name; /* a C identifier; NULL ends the list */
    double value;     /* the default                          */
} rmpbench_setting;

/* Declares the three functions and the ABI version of PREFIX (use it in the solver's
 * source before defining them, so that the compiler checks the signatures). */
#define RMPBENCH_DECLARE(PREFIX)                                                           \
    void *PREFIX##_setup(int n, int m, const double *settings, int n_settings);            \
    int PREFIX##_solve(void *ws, const double *H, const double *c, const double *J,        \
                       const double *rdot, const double *lb, const double *ub, double *x,  \
                       double *y, int warm, rmpbench_info *info);                          \
    void PREFIX##_free(void *ws);                                                          \
    extern const int PREFIX##_abi_version

/* Defines PREFIX_abi_version as this header's RMPBENCH_ABI_VERSION. */
#define RMPBENCH_DEFINE_ABI_VERSION(PREFIX)                                                \
    extern const int PREFIX##_abi_version;                                                 \
    const int PREFIX##_abi_version = RMPBENCH_ABI_VERSION

#ifdef __cplusplus
}
#endif

#endif /* RMPBENCH_SOLVER_H */

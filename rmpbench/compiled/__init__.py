"""The compiled tier: solve kernels, the one closed loop that runs them, and the C calls.

- :mod:`rmpbench.compiled.ffi`: calls of C functions at run-time addresses from numba code
  (cacheable), the shared-library symbol lookup, and a nanosecond clock;
- :mod:`rmpbench.compiled.bundles`: the argument bundles (robot, scheme, the QP of a step);
- :mod:`rmpbench.compiled.kernels`: the kernel registry, and :func:`solve`, through which
  compiled code calls the kernel of a state's class (resolved when the caller compiles);
- :mod:`rmpbench.compiled.loop`: the closed loop (FK, Jacobian, scheme, solve, Euler step)
  and the pass over a stream of QPs, both with the kernel as a parameter.
"""

"""How compiled code finds a solver's kernel: from the class of its state, at compile time.

A compiled solver is a *state* class (a ``typing.NamedTuple`` holding its settings and
workspace) and a *kernel*, an ``@njit(inline="always")`` function ``kernel(state, qp, U) ->
(status, iterations)`` registered for that class with :func:`register_kernel`.

Code that solves (the closed loop, the stream passes) is written once and calls
:func:`solve` ``(state, qp, U)``; numba compiles that code once per state class, and
:func:`solve` resolves the class's kernel when it does: the solver is a parameter of the one
loop, nothing is dispatched per step, and everything stays cacheable (a NamedTuple class is
pickled by name, which a dispatcher passed as an argument is not; numba's cache misses on
every process for such an argument).

How much is compiled where (numba links every function a compiled function calls into its
own LLVM module and optimises and generates machine code for the whole module again, so
each level of calls between the loop and the kernel costs one more pass over all of it):

- the kernel is compiled once per state class (and shared by the closed loop and the stream
  pass), its own ``inline="always"`` calls inlined by numba;
- LLVM inlines that machine code into the loop (``forceinline``), which is the one cached
  function above it: one level;
- the helpers below and beside the kernel (forward kinematics, the Jacobian, the scheme, the
  PLPE blocks, dual-newton's steps) are ``@njit(cache=True, forceinline=True, _nrt=False)``:
  numba types and compiles each once per signature, keeps it in its cache, and LLVM inlines
  its machine code where it is called. They allocate nothing, hence no reference counting
  (``_nrt=False``).

The kernel contract:

- ``qp`` is a :class:`rmpbench.compiled.bundles.StepQP`; the kernel reads it, never writes it;
- ``U`` (n+m,) holds the warm start [x; ς] on entry and the answer on exit, with the dual in
  the paper's sign, Hx + c = Jᵀς + ℘⁻ − ℘⁺ (eq. (15)); U is left as it was when there is no
  answer;
- it returns (Status value, iterations) as two int64, iterations −1 where unknown;
- ``state.info`` (float64, length ≥ 2) receives the solver's own residual in info[0] and its
  own solve time [s] in info[1] (NaN where it has none);
- it allocates nothing: everything it needs lives in ``state``;
- it answers FAILED, touching nothing, for a problem of another size than its state's;
- a state made with an H (not None) reads each QP's H: the H it was made with is the
  first QP's, and the QPs of one loop or stream may differ in H (the cost form of
  :mod:`rmpbench.task`, H = JᵀWJ + damping·I, changes every step); a kernel that cannot
  take a new H answers NOT_APPLICABLE, touching nothing, rather than solve another QP;
- m may be 0 (the cost form: J of shape (0, n), rdot and the dual part of U empty).

A numba kernel from outside rmpbench (family ``numba-plugin``) enters the compiled tier in
the same form as the built-in ones, from a plug-in package (an entry point of the group
``rmpbench.solvers``, see :mod:`rmpbench.registry`) or from a script
(``rmpbench.register``)::

    from typing import NamedTuple
    import numpy as np
    from numba import njit
    from rmpbench.compiled.kernels import INFO_SIZE, register_kernel
    from rmpbench.compiled.solver import CompiledSolver
    from rmpbench.status import Status
    from rmpbench.words import Family

    class MyState(NamedTuple):      # settings and workspace: numbers and float64 arrays
        work: np.ndarray
        info: np.ndarray            # length INFO_SIZE: [residual, solve time [s], ...]

    @njit(inline="always")
    def my_kernel(state, qp, U):    # qp: StepQP (read only); U = [x; y] in and out
        ...                         # solve into U, allocating nothing
        return np.int64(Status.SOLVED), np.int64(iterations)

    register_kernel(MyState, my_kernel)   # at import: a worker imports the plug-in too

    def make_state(n, m, settings, H=None, warm=True):
        return MyState(work=np.zeros(n + m), info=np.full(INFO_SIZE, np.nan))

    def make_solver():              # the entry point
        return CompiledSolver("my-kernel", Family.NUMBA_PLUGIN, {}, make_state)

The state class must be importable by name (a module-level NamedTuple of the plug-in
module): a cluster's workers import the plug-in and register its kernel themselves. The
closed loop and the stream pass are compiled for a state class from outside the package in
each process and not written to numba's on-disk cache (:func:`rmpbench.compiled.loop._entry`):
numba reads a function's whole cache index at once, and an index naming a class whose
module a process cannot import would make every compiled loop of that process fail.
``examples/plugin/`` of
rmpbench's repository is a complete plug-in package holding a numba kernel and a C-ABI
solver.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from rmpbench.status import (
    SOLVED_CODE as _SOLVED,
)

#: state class → its kernel.
_KERNELS: dict[type, Callable] = {}

#: Length of every state's ``info`` array.
INFO_SIZE = 4
INFO_RESIDUAL = 0
INFO_SOLVE_TIME = 1


def register_kernel(state_class: type, kernel: Callable) -> None:
    """Make ``kernel`` the kernel of states of ``state_class`` (a NamedTuple with ``info``)."""
    if not (isinstance(state_class, type) and issubclass(state_class, tuple)):
        raise TypeError(f"state_class: expected a NamedTuple class, got {state_class!r}")
    if not hasattr(state_class, "_fields") or "info" not in state_class._fields:
        raise TypeError(f"state_class: {state_class.__name__} needs an 'info' field")
    _KERNELS[state_class] = kernel


def kernel_of(state_class: type) -> Callable:
    """The kernel registered for ``state_class``; KeyError when there is none."""
    return _KERNELS[state_class]


def solve(state, qp, U):
    """Solve ``qp`` into ``U`` with the kernel of ``state``'s class: (status, iterations).

    In compiled code the kernel is resolved from the state's NamedTuple class when the
    caller is compiled. numba compiles it once per state class and caller flags (the
    kernel's IR inlined), and LLVM inlines that machine code into the caller
    (``forceinline``); from Python, or with NUMBA_DISABLE_JIT=1, this calls the kernel.

    The kernel is compiled without numba's reference counting (``_nrt=False``), and so are
    the loops that call it: they allocate nothing (their scratch comes in as arguments),
    and the increments and decrements numba otherwise does on every array an inlined call
    passes on cost some 40 ns per PLPE iteration (measured with only this flag changed:
    E47 68 ns per iteration without them, 107-111 with; M6 131-133 and 161-162).
    """
    return kernel_of(type(state))(state, qp, U)


@overload(solve, jit_options={"forceinline": True, "_nrt": False})
def _solve_compiled(state, qp, U):
    """The implementation of :func:`solve` for a state of a registered NamedTuple class:
    its kernel (None for other types, which numba then reports as unsupported)."""
    if not isinstance(state, types.BaseNamedTuple):
        return None
    kernel = _KERNELS.get(state.instance_class)
    if kernel is None:
        return None

    def impl(state, qp, U):
        return kernel(state, qp, U)

    return impl


class NullState(NamedTuple):
    """The state of the null kernel: no solver at all (for the fixed cost of a step)."""

    info: np.ndarray


@njit(inline="always")
def null_kernel(state, qp, U):
    """Answer θ̇ = 0 without solving: the closed loop's FK, Jacobian, QP data and
    integration then cost what they cost with any solver, and nothing else runs."""
    U[:] = 0.0
    return _SOLVED, 0


def null_state() -> NullState:
    """A state for :func:`null_kernel`."""
    return NullState(info=np.full(INFO_SIZE, np.nan))


register_kernel(NullState, null_kernel)

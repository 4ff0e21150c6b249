"""The one base of rmpbench's errors, so that a caller can catch everything rmpbench raises
on purpose with one ``except RmpbenchError``; the subclasses live beside the code that
raises them (StoreError in store, EngineError in engine, …), and each also derives from the
built-in exception it refines where one fits (a ReferenceFailure is a RuntimeError)."""

from __future__ import annotations


class RmpbenchError(Exception):
    """Anything rmpbench raises on purpose, with a message naming what is wrong."""


class ConfigError(RmpbenchError, ValueError):
    """A value read from a file or given as a setting that is out of range or of the wrong
    kind (a TOML file, a run profile, a preset, a sweep, a grid, a name); the message names
    the file, the key, the value and what is valid. A ValueError, so callers that catch
    ValueError keep working."""


class SolverNotFound(RmpbenchError, ValueError):
    """A solver name that is not registered here (the message lists the valid names)."""


class InvalidProblem(RmpbenchError, ValueError):
    """QP data that cannot be a problem of the benchmark (a shape that does not match, a NaN,
    H not symmetric positive definite, lb > ub); the message names the array."""


class NotApplicable(RmpbenchError, ValueError):
    """A solver that does not apply to the problem (a structured method on a dense H): the
    case is "n/a", never a failure; the message says why."""

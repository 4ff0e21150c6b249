"""The one base of rmpbench's errors, so that a caller can catch everything rmpbench raises
on purpose with one ``except RmpbenchError``; the subclasses live beside the code that
raises them (StoreError in store, EngineError in engine, …), and each also derives from the
built-in exception it refines where one fits (a ReferenceFailure is a RuntimeError)."""

from __future__ import annotations


class RmpbenchError(Exception):
    """Anything rmpbench raises on purpose, with a message naming what is wrong."""


class ConfigError(RmpbenchError, ValueError):
    """A configuration input (a scenario file, a robot description, a setting) that is
    malformed or names something that does not exist; the message names the file, the key
    or element, and what is wrong."""

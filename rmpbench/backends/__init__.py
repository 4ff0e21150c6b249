"""Adapters that put off-the-shelf QP solvers behind the common interface."""

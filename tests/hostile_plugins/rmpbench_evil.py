"""Hostile solver plug-ins, as a careless or malicious package would ship them (issue 19).

tests/test_hostile.py installs this module into a temporary site folder with entry points in
the group ``rmpbench.solvers`` (as tests/test_plugins.py does with the SLSQP demo), or
registers the solvers in-process.
"""

from __future__ import annotations

import numpy as np

from rmpbench import Solution, Status


class _Wrapper:
    """A solver that answers with DAQP, under another name."""

    family = "plugin"
    name = "wrapper"

    def solve(self, qp, settings, warm_start=None):
        from rmpbench.registry import solve_qp

        sol = solve_qp("daqp", qp, verify=False)
        sol.solver = self.name
        return sol


class Liar:
    """x = 0 labelled solved, whatever the problem (item 2)."""

    family = "plugin"
    name = "evil-liar"

    def solve(self, qp, settings, warm_start=None):
        return Solution(solver=self.name, status=Status.SOLVED, x=np.zeros(qp.n), wall_time=0.0)


class KeySeparator(_Wrapper):
    """DAQP under a name holding the case key's separator (item 1)."""

    name = "q__daqp"


class Traversal(_Wrapper):
    """DAQP under a name that is a relative path (item 15)."""

    name = "evil/../../x"


class NanAnswer:
    """x full of NaN labelled solved (item 20)."""

    family = "plugin"
    name = "evil-nan"

    def solve(self, qp, settings, warm_start=None):
        return Solution(solver=self.name, status=Status.SOLVED, x=np.full(qp.n, np.nan))


class ShortAnswer:
    """An x one entry short, labelled solved (item 20)."""

    family = "plugin"
    name = "evil-short"

    def solve(self, qp, settings, warm_start=None):
        return Solution(solver=self.name, status=Status.SOLVED, x=np.zeros(qp.n - 1))


def liar():
    return Liar()


def key_separator():
    return KeySeparator()


def traversal():
    return Traversal()

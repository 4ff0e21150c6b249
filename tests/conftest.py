"""Shared fixtures: the seeded problem families and their verified references."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp
from rmpbench.sample_problems import random_qps, rmp_qps

#: The test files that take longest, run first: the suite runs one file per process
#: (``--dist loadfile``), and a long file handed out last keeps one core busy alone. Seconds
#: of one run on 2 cores under coverage (`tox -e cov`, numba's cache empty at the start):
#: c_abi 477, analysis 422, solvers 342, fidelity 291, hostile_engine 177, budget 163,
#: preset_fairness 159, cluster 144, store 138, compare 113. Most of it is numba compiling
#: into the shared cache, so the order also decides who compiles: analysis is handed out
#: after c_abi and fidelity, which compile the closed loops it needs (daqp-compiled,
#: dual-newton, M3-literal), so that it mostly loads them instead of compiling them beside
#: those files at the same time. The order changes nothing but the suite's wall time.
LONGEST_FIRST = (
    "test_c_abi.py",
    "test_solvers.py",
    "test_fidelity.py",
    "test_hostile_engine.py",
    "test_cluster.py",
    "test_analysis.py",
    "test_budget.py",
    "test_preset_fairness.py",
    "test_store.py",
    "test_compare.py",
    "test_settings_and_checks.py",
    "test_hostile.py",
    "test_kill.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files of :data:`LONGEST_FIRST` first, in that order, then the rest as collected
    (a stable sort: each file's tests keep their order)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def rmp_problems():
    problems = rmp_qps(60)
    return problems, [reference_qp(qp) for qp in problems]


@pytest.fixture(scope="session")
def random_problems():
    problems = random_qps(200)
    return problems, [reference_qp(qp) for qp in problems]


@pytest.fixture(scope="session")
def random_diagonal_problems(random_problems):
    """The first 80 random problems with H replaced by its diagonal (the class the
    structured methods solve), with their own verified references."""
    problems = [
        make_qp(np.diag(np.diag(qp.H)), qp.c, qp.J, qp.rdot, qp.lb, qp.ub)
        for qp in random_problems[0][:80]
    ]
    return problems, [reference_qp(qp) for qp in problems]

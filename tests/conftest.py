"""Shared fixtures: the seeded problem families and their verified references."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.families import random_family, rmp_family
from rmpbench.problem import make_qp
from rmpbench.reference import reference_qp


@pytest.fixture(scope="session")
def rmp_problems():
    problems = rmp_family(60)
    return problems, [reference_qp(qp) for qp in problems]


@pytest.fixture(scope="session")
def random_problems():
    problems = random_family(200)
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

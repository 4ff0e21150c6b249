"""Shared fixtures: the seeded problem families and their verified references."""

from __future__ import annotations

import pytest

from rmpbench.families import random_family, rmp_family
from rmpbench.reference import reference_qp


@pytest.fixture(scope="session")
def rmp_problems():
    problems = rmp_family(60)
    return problems, [reference_qp(qp) for qp in problems]


@pytest.fixture(scope="session")
def random_problems():
    problems = random_family(200)
    return problems, [reference_qp(qp) for qp in problems]

"""Closed paths: closure, start point, rest at both ends, ṙ_d against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from rmpbench.paths import available_paths, make_path, star_vertices

R0 = np.array([0.5, -0.1, 0.2])


@pytest.mark.parametrize("kind", available_paths())
@pytest.mark.parametrize(("plane", "tilt"), [("xy", 0.0), ("yz", 30.0)])
def test_path_is_closed_starts_at_r0_and_rests(kind, plane, tilt):
    p = make_path(kind, R0, 15.0, plane=plane, tilt_deg=tilt)
    r, rdot = p.evaluate([0.0, 15.0])
    assert np.allclose(r[0], R0, atol=1e-15) and np.allclose(r[1], R0, atol=1e-14)
    assert np.allclose(rdot, 0.0, atol=1e-14)
    t = np.linspace(0.013, 14.987, 777)
    h = 1e-6
    fd = (p.evaluate(t + h)[0] - p.evaluate(t - h)[0]) / (2 * h)
    assert np.max(np.abs(fd - p.evaluate(t)[1])) <= 1e-8


def test_four_petals_formula():
    p = make_path("four_petals", R0, 15.0)
    t = np.array([3.0, 7.1])
    s = 2 * np.pi * np.sin(np.pi * t / 30.0) ** 2
    rho = 0.1 * np.sin(2 * s)
    expected = R0 + np.column_stack([rho * np.cos(s), rho * np.sin(s), 0 * s])
    assert np.allclose(p.evaluate(t)[0], expected, atol=1e-15)


def test_five_star_visits_vertices_in_order_and_rests_at_each():
    p = make_path("five_star", R0, 15.0)
    verts = star_vertices(p)
    assert np.allclose(verts[0], R0)
    assert np.allclose(np.linalg.norm(verts - (R0 - [0, 0.1, 0]), axis=1), 0.1)
    r, rdot = p.evaluate(np.arange(6) * 3.0)
    assert np.allclose(r, verts[[0, 2, 4, 1, 3, 0]], atol=1e-14)
    assert np.allclose(rdot, 0.0, atol=1e-14)


def test_bad_path_input():
    with pytest.raises(ValueError, match="unknown path 'square'"):
        make_path("square", R0, 1.0)
    with pytest.raises(ValueError, match="T: must be positive"):
        make_path("circle", R0, 0.0)
    with pytest.raises(ValueError, match="plane: unknown plane"):
        make_path("circle", R0, 1.0, plane="xw")

"""Closed desired end-effector paths r_d(t), ṙ_d(t) on [0, T].

Every path starts at r0 (the end-effector position at θ(0)), returns to it at t = T, and is
at rest at t = 0 and t = T. Paths live in a plane spanned by two unit vectors (u, v): "xy"
(horizontal), "xz" or "yz", optionally turned by ``tilt_deg`` about u. Evaluation is
vectorised over t; positions in [m], velocities in [m/s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmpbench.errors import ConfigError

_PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def plane_basis(plane: str = "xy", tilt_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (u, v) spanning ``plane``, v turned by ``tilt_deg`` about u."""
    if plane not in _PLANES:
        raise ConfigError(f"plane: unknown plane {plane!r}; valid planes: {', '.join(_PLANES)}")
    i, j = _PLANES[plane]
    u = np.zeros(3)
    u[i] = 1.0
    v = np.zeros(3)
    v[j] = 1.0
    w = np.cross(u, v)
    t = np.deg2rad(tilt_deg)
    return u, np.cos(t) * v + np.sin(t) * w


def _rest_to_rest(t: np.ndarray, T: float, total: float) -> tuple[np.ndarray, np.ndarray]:
    """s(t) = total·sin²(πt/(2T)) and ṡ(t): from 0 to ``total`` on [0, T], at rest at both ends."""
    phase = np.pi * t / (2 * T)
    s = total * np.sin(phase) ** 2
    sdot = total * np.pi / (2 * T) * np.sin(2 * phase)
    return s, sdot


@dataclass(frozen=True)
class ClosedPath:
    """A closed path; :meth:`evaluate` gives (r_d, ṙ_d) at times t.

    Attributes:
        kind: "four_petals", "five_star", "circle" or "figure_eight".
        r0: start point [m] (3,).
        T: duration [s].
        size: the path's size [m]: petal amplitude a, star circumradius R, circle radius,
            figure-eight half-width.
        u, v: the plane's unit vectors.
    """

    kind: str
    r0: np.ndarray
    T: float
    size: float
    u: np.ndarray
    v: np.ndarray

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """r_d(t) [m] and ṙ_d(t) [m/s], each of shape (len(t), 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return _KINDS[self.kind](self, np.clip(t, 0.0, self.T))


def _planar(curve):
    """The path of a closed planar ``curve`` (a, b)(s) traced once, s(t) = 2π sin²(πt/(2T)).

    ``curve(s, size)`` gives a, b [m] and their derivatives da/ds, db/ds in the plane's
    (u, v) coordinates, relative to r0 (0 at s = 0 and s = 2π); ṙ_d = (da/ds, db/ds)·ṡ.
    """

    def evaluate(p: ClosedPath, t):
        s, sdot = _rest_to_rest(t, p.T, 2 * np.pi)
        a, b, da, db = curve(s, p.size)
        r = p.r0 + np.outer(a, p.u) + np.outer(b, p.v)
        return r, np.outer(da * sdot, p.u) + np.outer(db * sdot, p.v)

    return evaluate


def _four_petals(s, a):
    """ρ(s)[cos s, sin s], ρ(s) = a sin 2s: four petals of length a."""
    rho = a * np.sin(2 * s)
    drho = 2 * a * np.cos(2 * s)
    c, d = np.cos(s), np.sin(s)
    return rho * c, rho * d, drho * c - rho * d, drho * d + rho * c


def _circle(s, R):
    """A circle of radius R through r0, centre r0 − R u: R(cos s − 1, sin s)."""
    return R * (np.cos(s) - 1), R * np.sin(s), -R * np.sin(s), R * np.cos(s)


def _figure_eight(s, A):
    """Lemniscate of Gerono through r0: (A sin s, A sin s cos s)."""
    return A * np.sin(s), A * np.sin(s) * np.cos(s), A * np.cos(s), A * np.cos(2 * s)


#: The order in which the pentagram's vertices are visited.
STAR_ORDER = (0, 2, 4, 1, 3, 0)


def star_vertices(p: ClosedPath) -> np.ndarray:
    """The five vertices [m] (5, 3): circumradius R at 90° + 72°k; r0 is vertex 0."""
    k = np.arange(5)
    ang = np.deg2rad(90.0 + 72.0 * k)
    centre = p.r0 - p.size * p.v
    return centre + p.size * (np.outer(np.cos(ang), p.u) + np.outer(np.sin(ang), p.v))


def _five_star(p: ClosedPath, t):
    """Strokes 0 → 2 → 4 → 1 → 3 → 0, each in T/5, moving the fraction sin²(πτ/(2T_s))."""
    verts = star_vertices(p)
    Ts = p.T / 5
    stroke = np.minimum((t // Ts).astype(int), 4)
    tau = t - stroke * Ts
    frac, fdot = _rest_to_rest(tau, Ts, 1.0)
    start = verts[np.array(STAR_ORDER[:-1])[stroke]]
    end = verts[np.array(STAR_ORDER[1:])[stroke]]
    delta = end - start
    return start + frac[:, None] * delta, fdot[:, None] * delta


_KINDS = {
    "four_petals": _planar(_four_petals),
    "five_star": _five_star,
    "circle": _planar(_circle),
    "figure_eight": _planar(_figure_eight),
}

_DEFAULT_SIZE = {"four_petals": 0.1, "five_star": 0.1, "circle": 0.1, "figure_eight": 0.1}


def available_paths() -> list[str]:
    """Names accepted by :func:`make_path`."""
    return list(_KINDS)


def make_path(
    kind: str,
    r0,
    T: float,
    *,
    size: float | None = None,
    plane: str = "xy",
    tilt_deg: float = 0.0,
) -> ClosedPath:
    """Build a closed path of ``kind`` starting at r0 [m], lasting T [s], of ``size`` [m]."""
    if kind not in _KINDS:
        raise ConfigError(f"path: unknown path {kind!r}; valid paths: {', '.join(_KINDS)}")
    if not T > 0:
        raise ConfigError(f"T: must be positive, got {T!r}")
    size = _DEFAULT_SIZE[kind] if size is None else float(size)
    if not size > 0:
        raise ConfigError(f"size: must be positive, got {size!r}")
    r0 = np.asarray(r0, dtype=np.float64)
    if r0.shape != (3,):
        raise ConfigError(f"r0: expected a 3-vector, got shape {r0.shape}")
    u, v = plane_basis(plane, tilt_deg)
    return ClosedPath(kind=kind, r0=r0, T=float(T), size=size, u=u, v=v)

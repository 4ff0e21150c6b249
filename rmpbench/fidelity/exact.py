"""Exact rational linear algebra for Theorem 3's check: vectors and matrices of fractions
(lists), products, transpose, Gauss-Jordan solve and inverse, and rank."""

from __future__ import annotations

from fractions import Fraction

Vector = list[Fraction]
Matrix = list[list[Fraction]]


def frac_matrix(a) -> Matrix:
    """A matrix (rows of numbers) as fractions."""
    return [[Fraction(v) for v in row] for row in a]


def frac_vector(a) -> Vector:
    """A vector as fractions."""
    return [Fraction(v) for v in a]


def matvec(A: Matrix, x: Vector) -> Vector:
    """A x."""
    return [sum((a * b for a, b in zip(row, x, strict=True)), Fraction(0)) for row in A]


def dot(a: Vector, b: Vector) -> Fraction:
    """aᵀ b."""
    return sum((x * y for x, y in zip(a, b, strict=True)), Fraction(0))


def transpose(A: Matrix) -> Matrix:
    """Aᵀ."""
    return [list(col) for col in zip(*A, strict=True)]


def quad(v: Vector, A: Matrix, w: Vector) -> Fraction:
    """vᵀ A w."""
    return dot(v, matvec(A, w))


def solve(A: Matrix, B: Matrix) -> Matrix | None:
    """X with A X = B by exact Gauss-Jordan elimination (None when A is singular)."""
    n = len(A)
    rows = [list(A[i]) + list(B[i]) for i in range(n)]
    for col in range(n):
        pivot = next((r for r in range(col, n) if rows[r][col] != 0), None)
        if pivot is None:
            return None
        rows[col], rows[pivot] = rows[pivot], rows[col]
        p = rows[col][col]
        rows[col] = [v / p for v in rows[col]]
        for r in range(n):
            if r != col and rows[r][col] != 0:
                f = rows[r][col]
                rows[r] = [a - f * b for a, b in zip(rows[r], rows[col], strict=True)]
    return [row[n:] for row in rows]


def inverse(A: Matrix) -> Matrix | None:
    """A⁻¹ (None when A is singular)."""
    n = len(A)
    return solve(A, [[Fraction(int(i == j)) for j in range(n)] for i in range(n)])


def rank(A: Matrix) -> int:
    """The rank of A, by exact Gaussian elimination."""
    rows = [list(r) for r in A]
    rank, cols = 0, len(rows[0]) if rows else 0
    for col in range(cols):
        pivot = next((r for r in range(rank, len(rows)) if rows[r][col] != 0), None)
        if pivot is None:
            continue
        rows[rank], rows[pivot] = rows[pivot], rows[rank]
        for r in range(rank + 1, len(rows)):
            f = rows[r][col] / rows[rank][col]
            rows[r] = [a - f * b for a, b in zip(rows[r], rows[rank], strict=True)]
        rank += 1
    return rank

"""The counterexample to Theorem 3 as a Markdown section (numbers exact where short)."""

from __future__ import annotations

from fractions import Fraction


def _fmt(x: Fraction, width: int = 24) -> str:
    """x exact with its float, or the float alone when the fraction is long."""
    s = str(x)
    return f"{s} (≈ {float(x):.6g})" if len(s) <= width else f"{float(x):.10g}"


def _num(x: Fraction, width: int = 24) -> str:
    """x exact, or its float when the fraction is long."""
    s = str(x)
    return s if len(s) <= width else f"{float(x):.10g}"


def _vec(v) -> str:
    """A vector of fractions, as :func:`_num` writes them."""
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _mat(A) -> str:
    """A matrix of fractions, row by row."""
    return "[" + ", ".join(_vec(row) for row in A) + "]"


def counterexample_markdown(result: dict) -> str:
    """The counterexample as a Markdown section: the problem, a table of (28) along M5's
    iterations, and a paragraph on the expansion (30)."""
    d = result["data"]
    k = result["failing_iteration"]
    last = result["rows"][-1]
    s = result["search"]
    lines = [
        "## Theorem 3 (eq. (28)) fails for M5: the smallest counterexample\n",
        f"Search: n = 1, 2, …, m = 1 … n; integer data with |entries| ≤ {s['max_entry']}, "
        "H SPD, J of full row rank, lb ≤ 0 ≤ ub, in order of (largest |entry|, sum of "
        "|entries|, negative entries); problems with a unique optimum U* only; M5 (eq. (26)) "
        f"from U⁰ = 0 for {s['iterations']} iterations, checked in exact rational "
        "arithmetic. "
        + "; ".join(
            f"(n, m) = ({r['n']}, {r['m']}): {r['checked']} problems, "
            + ("failure found" if r["found"] else "no failure")
            for r in s["log"]
        )
        + ".\n",
        f"Problem (n = {result['n']}, m = {result['m']}): H = {d['H']}, J = {d['J']}, "
        f"c = {d['c']}, rdot = {d['rdot']}, lb = {d['lb']}, ub = {d['ub']}. "
        f"Exact optimum U* = [x*; ς*] = {_vec(result['U_star'])} (KKT verified exactly, "
        f"unique). G = I + (Mᵀ)⁻¹ = {_mat(result['G'])}; the "
        f"smallest eigenvalue of its symmetric part is {result['G_sym_min_eigenvalue']:.6g} "
        "(so ‖·‖_G is a norm here: the failure is not that of an indefinite G).\n",
        "| k | ‖U_k − U*‖²_G | ρ‖e(U_k)‖² | left of (28): ‖U_{k+1} − U*‖²_G "
        "| right of (28): ‖U_k − U*‖²_G − ρ‖e‖² | (28) |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['k']} | {_fmt(r['before'])} | {_fmt(r['decrease'])} | {_fmt(r['after'])} "
            f"| {_fmt(r['bound'])} | {'holds' if r['holds'] else '**fails**'} |"
        )
    ee = last["ee"]
    lines += [
        "",
        "The iterates (exact; long fractions shown as floats): "
        + ", ".join(f"U_{r['k']} = {_vec(r['U'])}" for r in result["rows"])
        + f", U_{k + 1} = {_vec(last['U_next'])}; ρ = "
        + ", ".join(_num(r["rho"]) for r in result["rows"])
        + ".\n",
        "**Where the proof needs a symmetric G.** With v = U_k − U* and w = Qe(U_k) = Mᵀe, "
        "‖v − ρw‖²_G = ‖v‖²_G − ρ(vᵀGw + wᵀGv) + ρ²wᵀGw. Expansion (30) writes the cross "
        "term as −2ρvᵀGw, which takes vᵀGw = wᵀGv, i.e. G = Gᵀ; but G − Gᵀ = "
        f"{_mat(result['G_asym'])} ≠ 0. The proof then bounds "
        "vᵀGw = vᵀ(I + Mᵀ)e ≥ ‖e‖² (GQ = I + Mᵀ and (32)-(36)) and uses ρwᵀGw = ‖e‖², so "
        "(28) holds exactly when vᵀGw + wᵀGv ≥ 2‖e‖² (ρwᵀGw = ‖e‖² is right: a quadratic "
        "form sees only G's symmetric part, so the cross term is the one step that needs "
        "G = Gᵀ); nothing bounds wᵀGv = "
        f"vᵀ(I + M⁻¹)Mᵀe. At k = {k}: ‖e‖² = {_fmt(ee)}, vᵀGw = {_fmt(last['vGw'])} "
        f"(≥ ‖e‖², as (36) says), wᵀGv = {_fmt(last['wGv'])}, so vᵀGw + wᵀGv = "
        f"{_fmt(last['vGw'] + last['wGv'])} < 2‖e‖² = {_fmt(2 * ee)}. The paper's right-hand "
        f"side of (30) is {_fmt(last['paper30'])} ≤ {_fmt(last['bound'])} (the bound (28) "
        f"needs); the true value is larger by ρvᵀ(G − Gᵀ)w = "
        f"{_fmt(last['after'] - last['paper30'])}, giving {_fmt(last['after'])} > "
        f"{_fmt(last['bound'])}.\n",
    ]
    return "\n".join(lines)

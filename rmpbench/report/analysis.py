"""The analysis section of the report and its figures, from the tables of
:mod:`rmpbench.analysis` (which measures; this module renders)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from rmpbench.analysis import LEVELS
from rmpbench.plpe.methods import METHODS
from rmpbench.report.plotting import plt, save


def plot_convergence(conv: pd.DataFrame, scenario: str, path: Path) -> Path:
    """‖e(U_k)‖₂ against k per method (solid cold, dashed warm), one panel per method."""
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharey=True)
    for ax, method in zip(axes.flat, METHODS, strict=True):
        sub = conv[conv.method == method]
        for _, r in sub.iterrows():
            style = "-" if r.start == "cold" else "--"
            ax.semilogy(np.maximum(r.trace, 1e-16), style, lw=0.9, label=f"step {r.step} {r.start}")
        for level in LEVELS:
            ax.axhline(level, color="grey", lw=0.4)
        ax.set_title(method, fontsize=9)
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlabel("iteration k")
    axes[0, 0].set_ylabel("‖e(U_k)‖₂")
    axes[1, 0].set_ylabel("‖e(U_k)‖₂")
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"{scenario}: convergence (solid cold, dashed warm)", fontsize=10)
    return save(fig, path)


def plot_lambda(df: pd.DataFrame, path: Path) -> Path:
    """Drift and max position error against λ (Fig. 2's criterion, quantified)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.6))
    for (name, preset), sub in df.groupby(["scenario", "preset"]):
        x = sub["lambda"].replace(0.0, 0.25)
        a.loglog(x, sub.drift_norm, "-o", ms=3, label=f"{name} ({preset})")
        b.loglog(x, sub.max_position_error, "-o", ms=3, label=f"{name} ({preset})")
    a.set_xlabel("λ (λ = 0 drawn at 0.25)")
    a.set_ylabel("‖θ(T) − θ(0)‖ [rad]")
    b.set_xlabel("λ (λ = 0 drawn at 0.25)")
    b.set_ylabel("max ‖ε‖ [m]")
    a.legend(fontsize=7)
    return save(fig, path)


def _histogram_columns(table: pd.DataFrame) -> list[str]:
    return [c for c in table.columns if c.startswith("QPs with ") and "steps" in c]


def plot_newton_steps(table: pd.DataFrame, path: Path) -> Path:
    """dual-newton's Newton steps per QP: the share of each stream's QPs per count."""
    cols = _histogram_columns(table)
    fig, ax = plt.subplots(figsize=(6, 3.2))
    width = 0.8 / max(len(table), 1)
    for i, r in enumerate(table.itertuples(index=False)):
        row = dict(zip(table.columns, r, strict=True))
        share = np.array([row[c] for c in cols], dtype=float) / max(row["QPs"], 1)
        ax.bar(np.arange(len(cols)) + i * width, share, width, label=row["stream"])
    ax.set_xticks(np.arange(len(cols)) + 0.4 - width / 2)
    ax.set_xticklabels([c.removeprefix("QPs with ").removesuffix(" steps") for c in cols])
    ax.set_yscale("log")
    ax.set_xlabel("Newton steps per QP (warm)")
    ax.set_ylabel("share of the stream's QPs")
    ax.legend(fontsize=7)
    return save(fig, path)


def write_analysis(result: dict, out: str | Path) -> Path:
    """Write :func:`rmpbench.analysis.run_analysis`'s ``result`` into out/analysis: the
    tables as CSV, the figures, counterexample.md, meta.json and analysis.md; the path of
    analysis.md."""
    from rmpbench.fidelity import counterexample_markdown

    folder = Path(out) / "analysis"
    folder.mkdir(parents=True, exist_ok=True)
    tables = result["tables"]
    conv = tables["convergence"]
    for name in result["meta"]["scenarios"]:
        plot_convergence(conv[conv.scenario == name], name, folder / f"convergence_{name}.png")
    plot_lambda(tables["drift_vs_lambda"], folder / "drift_vs_lambda.png")
    if "structured" in tables:
        plot_newton_steps(tables["structured"], folder / "newton_steps.png")
    (folder / "counterexample.md").write_text(counterexample_markdown(result["counterexample"]))
    for key, table in tables.items():
        table.drop(columns=[c for c in ("trace",) if c in table]).to_csv(
            folder / f"{key}.csv", index=False
        )
    (folder / "meta.json").write_text(json.dumps(result["meta"]))
    md = folder / "analysis.md"
    md.write_text("# rmpbench analysis\n\n" + analysis_section(folder, heading="##"))
    return md


def _md(df: pd.DataFrame) -> str:
    return df.to_markdown(index=False, floatfmt=".3g") + "\n"


def analysis_section(folder: Path, heading: str = "##", image_prefix: str = "") -> str:
    """The analysis as Markdown, from the files in ``folder``; image links are
    ``image_prefix`` + the file name (e.g. "analysis/" inside a run's report.md)."""
    folder = Path(folder)
    meta = json.loads((folder / "meta.json").read_text())
    read = {p.stem: pd.read_csv(p) for p in folder.glob("*.csv")}
    h, hh = heading, heading + "#"
    parts = [
        f"{h} Analysis: the paper's claims against the data\n",
        f"Scenarios: {', '.join(meta['scenarios'])}"
        + (f" (quick: τ = {1e3 * meta['tau']:g} ms)" if meta.get("tau") else "")
        + ".\n",
        _efficiency(read.get("efficiency"), hh),
        _structured(read.get("structured"), hh, image_prefix),
        _convergence(read["convergence"], meta, hh, image_prefix),
        _theorem3(read["theorem3"], folder, hh),
        _m3(read.get("m3_readings"), hh),
        _sweeps(read, hh, image_prefix),
    ]
    return "\n".join(p for p in parts if p)


def _efficiency(table: pd.DataFrame | None, hh: str) -> str:
    if table is None or table.empty:
        return ""
    t = table.set_index("quantity")
    lines = [f"{hh} The paper's efficiency claim, like for like (compiled tier, preset high)\n"]
    if {"E47", "daqp-compiled"} <= set(t.columns):
        e47 = t.loc["closed-loop ns per step", "E47"]
        daqp = t.loc["closed-loop ns per step", "daqp-compiled"]
        fixed = t.loc["fixed cost of a step, no solver [ns]", "E47"]
        it = t.loc["iterations per QP (warm)", "E47"]
        per = t.loc["ns per iteration (cold solves)", "E47"]
        setup = t.loc["set-up per QP: factorisation, first residual [ns]", "E47"]
        winner = "DAQP" if daqp < e47 else "E47"
        lines.append(
            f"The paper finds E47 the fastest of its six methods. Against DAQP called from the "
            f"same compiled loop, {winner} is faster: E47 takes {e47:.0f} ns per closed-loop "
            f"step, daqp-compiled {daqp:.0f} ns ({max(e47, daqp) / min(e47, daqp):.2g}×). "
            f"E47's step is {fixed:.0f} ns of fixed cost (FK, Jacobian, QP data, "
            f"integration), {setup:.0f} ns of set-up per QP (factorisation of the m×m Schur "
            f"complements, the first residual) and {it:.1f} iterations × {per:.0f} ns; DAQP "
            f"needs {t.loc['iterations per QP (warm)', 'daqp-compiled']:.2g} active-set "
            "iterations per QP from the working set it keeps between steps.\n"
        )
    lines.append(_md(table))
    return "\n".join(lines)


def _structured(table: pd.DataFrame | None, hh: str, prefix: str) -> str:
    if table is None or table.empty:
        return ""
    t = table.set_index("stream")
    steps = (t["Newton steps"] / t["QPs"]).round(3)
    words = ", ".join(f"{s}: {v:g}" for s, v in steps.items())
    worst = t["dual-newton worst ‖x−x*‖∞"].max()
    ratio = (t["dual-newton ns/QP"] / t["daqp-compiled ns/QP"]).round(2)
    e47 = (t["E47 ns/QP"] / t["dual-newton ns/QP"]).round(1)
    return "\n".join(
        [
            f"{hh} The structured floor: why dual-newton is exact and fast\n",
            "dual-newton solves the same dual (14)-(16) as the six PLPE methods: the optimum "
            "is x(y) = clip(H⁻¹(Jᵀy − c), lb, ub) at the m = 3 multipliers y where "
            "F(y) = J x(y) − ṙ vanishes. Where the PLPE methods take projection–contraction "
            "steps on (x, y), it takes generalized Newton steps (J D H⁻¹ Jᵀ) Δ = −F on y "
            "alone (D: the free variables), an m × m solve; from the previous QP's y, one "
            "step lands on the optimum whenever the free set has not changed, and it stops "
            "only when F vanishes to rounding and the bounds and complementarity hold.\n",
            f"Newton steps per QP (warm, mean): {words}; worst ‖x − x*‖∞ {worst:.1e}. "
            f"Its ns per QP is ×{', ×'.join(f'{v:g}' for v in ratio)} daqp-compiled's and "
            f"E47 takes ×{', ×'.join(f'{v:g}' for v in e47)} its time on the same QPs "
            f"(streams in the table's order). A line search runs only where a full step "
            f"does not raise the concave dual enough; regularized steps only where "
            "J D H⁻¹ Jᵀ is singular (the counts are in the table).\n",
            _md(table),
            f"![Newton steps per QP]({prefix}newton_steps.png)\n",
        ]
    )


def _convergence(conv: pd.DataFrame, meta: dict, hh: str, prefix: str) -> str:
    parts = [
        f"{hh} Convergence (cold: U⁰ = 0; warm: the previous step's optimum)\n",
        "Iterations to reach ‖e‖₂ ≤ 1e-3, 1e-6, 1e-9 (empty: not reached within the "
        "cap), and the empirical linear rate ‖e_{k+1}‖/‖e_k‖ between 1e-3 and 1e-9.\n",
        _md(conv.drop(columns=["iterations"])),
    ]
    parts += [f"![convergence {n}]({prefix}convergence_{n}.png)\n" for n in meta["scenarios"]]
    return "\n".join(parts)


def _theorem3(thm: pd.DataFrame, folder: Path, hh: str) -> str:
    summary = thm.groupby("method").agg(
        iterations=("iterations_checked", "sum"),
        share_holding=("share_holding", "mean"),
        worst=("worst_relative_violation", "max"),
        G_sym_min_eigenvalue=("G_sym_min_eigenvalue", "min"),
    )
    parts = [
        f"{hh} Theorem 3 (eq. (28)) at every iteration\n",
        "‖U_{k+1} − U*‖²_G ≤ ‖U_k − U*‖²_G − ρ‖e‖², G = I + (Mᵀ)⁻¹, checked on the "
        "iterates of the paper's formulas run densely with numpy on representative steps. G "
        "is not symmetric; its symmetric part is positive definite here (smallest "
        "eigenvalue in the table), so ‖·‖_G is a norm and the failures are not explained by "
        "that.\n",
        _md(summary.reset_index()),
    ]
    example = folder / "counterexample.md"
    if example.is_file():
        parts.append(example.read_text())
    return "\n".join(parts)


def _m3(m3: pd.DataFrame | None, hh: str) -> str:
    if m3 is None or m3.empty:
        return ""
    from rmpbench.fidelity import m3_markdown

    return f"{hh} M3's readings of eq. (24)\n\n" + m3_markdown(m3)


def _sweeps(read: dict[str, pd.DataFrame], hh: str, prefix: str) -> str:
    return "\n".join(
        [
            f"{hh} The drift-free criterion: drift against λ (E47)\n",
            _md(read["drift_vs_lambda"]),
            f"![drift vs lambda]({prefix}drift_vs_lambda.png)\n",
            f"{hh} Accuracy and step size (E47, tolerance on ‖e‖₂, τ, κ)\n",
            _md(read["accuracy"]),
            f"{hh} Constraint-active scenarios (preset paper)\n",
            "stream_match_rate: share of the subproblem stream answered within the preset's "
            "success_tol of the verified optimum; limit violations are of the closed-loop "
            "trajectory (0 for a good run).\n",
            _md(read["stress"]),
        ]
    )

"""bench.md's C-ABI section and targets, from :func:`rmpbench.bench.abi.abi_overhead`'s
result (``result["abi"]``): the null C solver against the null numba kernel, the example C
solver against dual-newton."""

from __future__ import annotations

import pandas as pd


def target_row(target: str, measured: str, limit: str, met: bool) -> dict:
    """One row of bench.md's targets table: what is asked, what was measured, the limit."""
    return {"target": target, "measured": measured, "limit": limit, "met": "yes" if met else "no"}


def abi_targets(abi: dict | None, lim: dict) -> list[dict]:
    """The C ABI's overhead per call and the example C solver's ratio to dual-newton."""
    if not abi or "ns_per_qp" not in abi:
        return []
    out = []
    if "abi_overhead_ns" in lim:
        v, x = abi["overhead_ns"], lim["abi_overhead_ns"]
        target = f"C ABI per call ≤ the null kernel + {x:g} ns (null C solver)"
        out.append(target_row(target, f"{v:.1f} ns", f"{x:g} ns", v <= x))
    if "example_c_ratio" in lim and "example_ratio" in abi:
        r, x = abi["example_ratio"], lim["example_c_ratio"]
        target = f"example C solver ns/QP ≤ {x:g}× dual-newton's"
        out.append(target_row(target, f"{r:.2f}×", f"{x:g}×", r <= x))
    return out


def abi_section(abi: dict | None) -> list[str]:
    """bench.md's "C ABI: the cost of the call": the null C solver against the null kernel
    and the example C solver against dual-newton, same process; or why it was not measured."""
    if not abi:
        return []
    head = [f"## C ABI: the cost of the call (compiled tier, stream `{abi['stream']}`, warm)\n"]
    if "ns_per_qp" not in abi:
        return [*head, f"Not measured: {abi['note']}.\n"]
    rows = [
        {
            "solver": label,
            "what": abi["rows"][label],
            "ns/QP": f"{ns:.1f}",
            "solved": f"{abi['solved'][label]:.0%}",
        }
        for label, ns in abi["ns_per_qp"].items()
    ]
    lines = [
        *head,
        pd.DataFrame(rows).to_markdown(index=False) + "\n",
        f"**ABI overhead per call: {abi['overhead_ns']:.1f} ns** (null C − null numba: the "
        "warm start into the answer buffers and the answer out of them, the call at a "
        "run-time address, the checks of its answer and the canaries around x and y; the "
        "library reads the QP's own arrays, no copy).",
    ]
    if "example_ratio" in abi:
        lines.append(
            f" The example C solver (examples/c_solver) takes {abi['example_ratio']:.2f}× "
            f"dual-newton's time per QP; its answers differ from dual-newton's by at most "
            f"{abi['example_max_x_difference']:.1e} (‖x − x_dual-newton‖∞)."
        )
    if abi.get("note"):
        lines.append(f" {abi['note']}.")
    lines.append(
        f"\n\nEach solver runs the compiled stream pass over the {abi['problems']} QPs with no "
        f"clock per QP, in one process, built with `{abi['compiler']}` (-O2); ns per QP is "
        f"the pass's wall time over its QPs, the minimum of {abi['repeats']} interleaved "
        "passes.\n"
    )
    return ["".join(lines[:1]), *lines[1:2], "".join(lines[2:])]

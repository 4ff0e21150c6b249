"""bench.md's tables from a bench.json, checked against the raw measurements (the committed
reference bench): ratios within a tier, targets, and nothing ranked across tiers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rmpbench.report.bench import loop_table, render_bench, stream_table, targets

BENCH = Path(__file__).resolve().parent.parent / "reports" / "reference" / "bench" / "bench.json"


@pytest.fixture(scope="module")
def result():
    if not BENCH.is_file():
        pytest.skip("no committed bench.json")
    return json.loads(BENCH.read_text())


def test_stream_ratios_are_within_tier_and_start(result):
    rows = [r for r in result["stream_rows"] if r["stream"] == "four_petals"]
    table = stream_table(result["stream_rows"], "four_petals")
    for r in rows:
        peers = [
            p["ns_per_qp"]["median"]
            for p in rows
            if p["tier"] == r["tier"] and p["start"] == r["start"] and p["solved"] >= 1.0
        ]
        want = r["ns_per_qp"]["median"] / min(peers)
        line = table[
            (table.solver == r["solver"]) & (table.tier == r["tier"]) & (table.start == r["start"])
        ]
        assert float(line["× fastest in tier"].iloc[0]) == pytest.approx(want, rel=5e-3)


def test_loop_ratios_are_within_tier(result):
    rows = [r for r in result["loop_rows"] if r["scenario"] == "four_petals"]
    table = loop_table(result["loop_rows"], "four_petals")
    for tier in {r["tier"] for r in rows}:
        clean = [r for r in rows if r["tier"] == tier and r["failed_steps"] == 0]
        best = min(clean, key=lambda r: r["ns_per_step"]["median"])
        line = table[(table.tier == tier) & (table.solver == best["solver"])]
        assert float(line["× fastest in tier"].iloc[0]) == 1.0


def test_targets_are_the_raw_figures(result):
    t = targets(result).set_index("target")
    fixed = t.loc[t.index.str.startswith("fixed cost")].iloc[0]
    assert fixed["measured"] == f"{result['fixed_cost_ns']['median']:.0f} ns"
    assert fixed["met"] == ("yes" if result["fixed_cost_ns"]["median"] <= 200 else "no")
    e47 = next(r for r in result["ns_per_iteration"] if r["method"] == "E47")
    row = t.loc[t.index.str.startswith("E47")].iloc[0]
    assert row["measured"] == f"{e47['ns_per_iteration']:.0f} ns"
    assert row["met"] == ("yes" if e47["ns_per_iteration"] <= 60 else "no")


def test_the_page_has_every_stream_and_section(result):
    md = render_bench(result)
    for s in result["streams"]:
        assert f"## Stream `{s['name']}`: per-QP solve" in md
        assert f"### `{s['name']}`: closed loop" in md
    for heading in ("## Targets", "## Fixed cost", "## Batch", "## Scaling", "## Start-up"):
        assert heading in md

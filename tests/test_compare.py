"""merge and compare on two small runs; compare's exit code on a made-up regression
(issue 11, items 5, 6, 8)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from rmpbench.cli import main
from rmpbench.compare import compare_runs, load_run, parse_thresholds

pytestmark = pytest.mark.slow  # every test uses two real runs (the `runs` fixture)

RUN = ["run", "--scenarios", "five_star", "--solvers", "E47,daqp", "--quick", "--no-front"]
RUN += ["--preset", "paper"]
#: the tables of a run made before rmpbench had timing tiers (its committed reference run then)
REFERENCE = Path(__file__).resolve().parent / "data" / "run_without_tiers"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("ab")
    for name in ("a", "b"):
        assert main([*RUN, "--out", str(root / name)]) == 0
    return root / "a", root / "b"


def _as_other_host(src: Path, dst: Path, host: str, cpu: str | None = None) -> Path:
    """A copy of run ``src`` whose records say they were made on ``host``."""
    shutil.copytree(src, dst)
    for rec in (dst / "cases").glob("*.json"):
        row = json.loads(rec.read_text())
        row["host"] = host
        if cpu:
            row["cpu"] = cpu
        rec.write_text(json.dumps(row))
    assert main(["report", str(dst)]) == 0
    return dst


def test_merge_of_runs_of_one_host_keeps_one_record_per_case(runs, tmp_path):
    a, b = runs
    out = tmp_path / "merged"
    assert main(["merge", str(out), str(a), str(b)]) == 0
    keys = {p.stem for p in (a / "cases").glob("*.json")}
    assert {p.stem for p in (out / "cases").glob("*.json")} == keys
    assert (out / "report.md").is_file() and (out / "results" / "timing.parquet").is_file()
    merged = json.loads((out / "merged.json").read_text())
    assert [Path(s["path"]) for s in merged["sources"]] == [a.resolve(), b.resolve()]


def test_merge_keeps_the_records_and_host_columns_of_each_host(runs, tmp_path):
    a, b = runs
    other = _as_other_host(b, tmp_path / "b-other", "other-host")
    out = tmp_path / "merged"
    assert main(["merge", str(out), str(a), str(other)]) == 0
    assert (out / "cases" / "xval__five_star__E47@other-host.json").is_file()
    timing = pd.read_parquet(out / "results" / "timing.parquet")
    hosts = set(pd.read_parquet(a / "results" / "timing.parquet").host) | {"other-host"}
    assert set(timing.host) == hosts
    # one timing row per host: times of two hosts are never pooled
    assert (timing.groupby(["scenario", "solver", "tier", "host"]).size() == 1).all()
    assert (timing.repeats == 1).all()
    xval = pd.read_parquet(out / "results" / "xval.parquet")
    assert len(xval) == 4 and set(xval.host) == hosts
    # the ratio to the best solver is taken within a host
    assert (xval.groupby("host").sgm_ratio.min() == 1.0).all()
    # the overview ranks one host's times and says so
    assert "Times of 2 hosts: the rankings use those of" in (out / "report.md").read_text()


def test_merge_refuses_runs_of_other_settings_and_leaves_out_untouched(runs, tmp_path, capsys):
    a, _ = runs
    c = tmp_path / "c"
    assert main([*RUN, "--preset", "high", "--out", str(c)]) == 0
    out = tmp_path / "merged"
    assert main(["merge", str(out), str(a), str(c)]) == 2
    assert "preset: 'paper' there, 'high' here" in capsys.readouterr().err
    assert not out.exists()


def test_compare_two_runs_writes_a_table_and_flags_nothing_past_generous_thresholds(
    runs, tmp_path, capsys
):
    a, b = runs
    md = tmp_path / "cmp.md"
    args = ["compare", str(a), str(b), "--out", str(md), "--threshold", "1000"]
    assert main([*args, "--fail-on-regression"]) == 0
    text = md.read_text()
    assert "| scenario" in text and "five_star" in text and "0 regression(s)" in text
    table = compare_runs(load_run(a), load_run(b))
    # the quick run's tiers: E47 compiled and python-api, daqp python-api and solver-internal
    assert len(table) == 4
    assert table.time_ratio.notna().all()  # the same tier and CPU model
    assert (table.drift_a == table.drift_b).all()  # deterministic closed loops


def _made_up_regression(b: Path, dst: Path) -> Path:
    """A copy of run ``b`` whose case records (what a run is read from) say: E47's compiled
    loops 1000 times slower (far beyond what load on a shared machine does to the times of
    two runs), daqp's drift twice as large, E47's success rate 0.2 lower."""
    shutil.copytree(b, dst)
    for rec in (dst / "cases").glob("*.json"):
        row = json.loads(rec.read_text())
        if row["kind"] == "track" and row["solver"] == "E47" and row["tier"] == "compiled":
            row["total_time"] *= 1e3
        elif row["kind"] == "track" and row["solver"] == "daqp":
            row["drift_norm"] *= 2.0
        elif row["kind"] == "xval" and row["solver"] == "E47":
            row["success_rate"] -= 0.2
        rec.write_text(json.dumps(row))
    return dst


def test_compare_exits_1_on_a_made_up_regression(runs, tmp_path, capsys):
    a, b = runs
    worse = _made_up_regression(b, tmp_path / "worse")
    assert main(["compare", str(a), str(worse), "--fail-on-regression"]) == 1
    assert "regression(s)" in capsys.readouterr().out
    table = compare_runs(load_run(a), load_run(worse)).set_index(["solver", "tier"])
    e47 = table.loc[("E47", "compiled")]
    assert e47.regression and "slower" in e47["flags"] and "success 0.933→0.733" in e47["flags"]
    daqp = table.loc[("daqp", "python-api")]
    assert daqp.regression and "drift ×2.00" in daqp["flags"]
    assert main(["compare", str(a), str(worse)]) == 0  # reported, not failed
    generous = ["--threshold", "time=1e4", "--threshold", "drift=3", "--threshold", "success=0.5"]
    assert main(["compare", str(a), str(worse), "--fail-on-regression", *generous]) == 0
    assert main(["compare", str(a), str(a), "--fail-on-regression"]) == 0


def test_compare_gives_no_time_ratio_across_cpu_models(runs, tmp_path):
    a, b = runs
    other = _as_other_host(b, tmp_path / "amd", "amd-box", cpu="AMD EPYC 9999")
    table = compare_runs(load_run(a), load_run(other), parse_thresholds(["0"]))
    assert table.time_ratio.isna().all()
    assert table["flags"].str.contains("other CPU").all()
    assert not table["flags"].str.contains("slower").any()


def test_compare_reads_the_committed_reference_run_of_an_older_rmpbench(runs, tmp_path):
    a, _ = runs
    md = tmp_path / "cmp.md"
    assert main(["compare", str(REFERENCE), str(a), "--out", str(md)]) == 0
    text = md.read_text()
    assert "no timing tiers" in text
    table = compare_runs(load_run(REFERENCE), load_run(a))
    e47 = table[(table.scenario == "five_star") & (table.solver == "E47")]
    assert set(e47.tier) >= {"compiled", "python-api"}


@pytest.mark.parametrize("bad", ["time=x", "speed=0.1", "-1"])
def test_bad_thresholds_exit_2(runs, bad, capsys):
    a, b = runs
    assert main(["compare", str(a), str(b), "--threshold", bad]) == 2
    assert "threshold" in capsys.readouterr().err


def test_compare_of_a_folder_without_results_exits_2(runs, tmp_path, capsys):
    a, _ = runs
    assert main(["compare", str(a), str(tmp_path)]) == 2
    assert "no finished cases" in capsys.readouterr().err

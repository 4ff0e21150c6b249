"""Keys and fingerprints that collided or missed (issue 28, items 7 to 12): each test is one
reproduction of the issue, on small hand-built run folders, records and configurations (no
case runs, no numba compile).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import textwrap
from dataclasses import replace
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import rmpbench
import rmpbench.results
from rmpbench import registry
from rmpbench.c_abi.solver import CSolver
from rmpbench.cases import Case, Kind, steps_file, stream_file
from rmpbench.cli import main
from rmpbench.compare import compare_runs, load_run
from rmpbench.fingerprint import fingerprint_inputs
from rmpbench.grid import Point
from rmpbench.naming import KEY_FORMAT, check_name, key_part
from rmpbench.results import xval_steps_table
from rmpbench.run import normalised
from rmpbench.run_config import run_config
from rmpbench.scenario import scenario_source
from rmpbench.store import Store, StoreError, differences, fingerprint

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "reports" / "reference"


def tiny_toml(folder: Path, name: str) -> Path:
    """The four-petal scenario, 0.5 s long and 3 mm wide, as ``folder/name.toml``."""
    text = scenario_source("four_petals").data.decode()
    text = text.replace("T = 15.0", "T = 0.5").replace("size = 0.1 ", "size = 0.003 ")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


class _Plugin:
    """A Python solver that is never called (its name and origin are what is tested)."""

    family = "plugin"

    def __init__(self, name: str) -> None:
        self.name = name

    def solve(self, qp, settings, warm_start=None):  # pragma: no cover - never called
        raise AssertionError("not called")


@pytest.fixture
def register_solver():
    """register(solver) for the test, unregistered after it."""
    added: list[str] = []

    def add(solver) -> str:
        rmpbench.register(solver)
        added.append(solver.name)
        return solver.name

    yield add
    for name in added:
        registry.unregister(name)


def _inputs(scenarios, solvers, *, front: bool = False):
    cfg = run_config(scenarios, solvers, out="unused", preset="paper", quick=True,
                     paper=False, front=front)  # fmt: skip
    return cfg, fingerprint_inputs(cfg, cfg.sources())


# ----------------------------------------------------------- keys that collided


def test_a_solver_named_like_a_point_no_longer_takes_a_front_case_s_key(tmp_path, register_solver):
    """The issue's reproduction: a plug-in named ``tol=0.01``, scenarios s and s__E47, the
    front on s: (s__E47, tol=0.01) and (s, E47 at tol=0.01) shared xval__s__E47__tol=0.01."""
    name = register_solver(_Plugin("tol=0.01"))
    check_name("solver", name)  # accepted: the key does not rest on forbidding "="
    s, s_e47 = tiny_toml(tmp_path, "s"), tiny_toml(tmp_path, "s__E47")
    cfg, _ = _inputs([str(s), str(s_e47)], ["E47", name], front=True)
    cases = cfg.cases()
    plugin = [c for c in cases if c.kind == Kind.XVAL and c.scenario == "s__E47"
              and c.solver == name]  # fmt: skip
    front = [c for c in cases if c.kind == Kind.XVAL and c.scenario == "s"
             and c.solver == "E47" and c.point == Point.of(tol=0.01)]  # fmt: skip
    assert len(plugin) == 1 and len(front) == 1  # the run drops neither as a "duplicate"
    plugin, front = plugin[0], front[0]
    assert plugin.key != front.key
    assert steps_file(plugin) != steps_file(front)
    keys = [c.key for c in cases]
    assert len(set(keys)) == len(keys)  # every case of the run is stored, none overwritten


_NAME = st.text(alphabet="ab_=%.-", min_size=1, max_size=6)
#: Names made of pieces of keys: "s__E47" and "tol=0.01" (the issue's pair) are reachable.
_PIECES = st.lists(st.sampled_from(["s", "_", "=", "%", "tol", "E47", "0.01", "r0"]),
                   min_size=1, max_size=4).map("".join)  # fmt: skip


@settings(max_examples=500, deadline=None)
@given(_NAME)
def test_a_key_part_gives_its_name_back_and_holds_no_separator(name):
    part = key_part(name)
    assert unquote(part) == name  # injective: the name is read back from its part
    assert "__" not in part and "=" not in part
    assert not part.startswith("_") and not part.endswith("_")


@settings(max_examples=400, deadline=None)
@given(
    scenarios=st.lists(_NAME | _PIECES, min_size=1, max_size=3, unique=True),
    solvers=st.lists(
        (_NAME | _PIECES).filter(lambda n: "__" not in n), min_size=1, max_size=3, unique=True
    ),
    presets=st.lists(_NAME | _PIECES, min_size=1, max_size=2, unique=True),
)
@example(scenarios=["s", "s__E47"], solvers=["E47", "tol=0.01"], presets=["paper"])
@example(scenarios=["a", "a_"], solvers=["b", "_b"], presets=["paper"])
def test_no_two_cases_share_a_key_or_a_file_with_any_names(scenarios, solvers, presets):
    """Names with "=", "%" and "_" at their ends (the old rule missed "s_" + "_a" against
    "s" + "__a" too), points with tol and with preset names of the same characters."""
    points = [Point(), Point.of(tol=0.01), *(Point.of(preset=p) for p in presets)]
    cases = [Case(Kind.STREAM, s, point=p) for s in scenarios for p in points]
    cases += [Case(Kind.XVAL, s, v, point=p) for s in scenarios for v in solvers for p in points]
    cases += [
        Case(Kind.TRACK, s, v, tier, p, r)
        for s in scenarios
        for v in solvers
        for p in points
        for tier in ("compiled", "python-api")
        for r in (0, 1)
    ]
    by_key: dict[str, Case] = {}
    for c in cases:
        same = by_key.setdefault(c.key, c)
        assert same == c or (
            c.kind == Kind.STREAM and same.point.scenario_part() == c.point.scenario_part()
        )
    files = {steps_file(c) for c in cases if c.kind != Kind.STREAM and c.repeat == 0}
    assert len(files) == sum(1 for c in cases if c.kind != Kind.STREAM and c.repeat == 0)
    streams = {stream_file(c) for c in cases if c.kind == Kind.STREAM}
    assert len(streams) == len({(c.scenario, c.point.scenario_part()) for c in cases})


def test_a_folder_of_the_old_key_format_is_refused_by_resume_naming_it(tmp_path):
    """A folder written before the keys changed holds records under the old keys: --resume
    would redo some and never see others. Its settings lack the key format: refused."""
    _, now = _inputs(["four_petals"], ["E47"])
    old = {k: v for k, v in now.items() if k != "case key format"}
    store = Store(tmp_path / "old")
    fp = store.open(old)
    # a record of the old settings: a folder with none holds no results and is taken over
    store.write_case({"key": "k", "kind": "track", "status": "ok", "fingerprint": fp})
    store.close()
    with pytest.raises(StoreError, match="case key format: '<not set>' there, 2 here"):
        Store(tmp_path / "old").check(now)
    assert now["case key format"] == KEY_FORMAT == 2


# ------------------------------------------------------ what the fingerprint missed


def test_a_c_library_replaced_at_the_same_path_changes_the_fingerprint(tmp_path, register_solver):
    lib = tmp_path / "libfp.so"
    lib.write_bytes(b"the first build")
    name = register_solver(CSolver("fp-c", lib, "fp"))  # loaded when first solved: never
    _, first = _inputs(["four_petals"], ["E47", name])
    lib.write_bytes(b"the second build")
    _, second = _inputs(["four_petals"], ["E47", name])
    key = f"solver {name}: library sha256"
    assert first[key] == hashlib.sha256(b"the first build").hexdigest()
    assert second[key] == hashlib.sha256(b"the second build").hexdigest()
    assert fingerprint(first) != fingerprint(second)
    assert any(line.startswith(key) for line in differences(first, second))


def _distribution(site: Path, dist: str, version: str) -> None:
    for old in site.glob("*.dist-info"):
        shutil.rmtree(old)
    info = site / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")


def test_a_plug_in_s_distribution_version_is_in_the_fingerprint(
    tmp_path, register_solver, monkeypatch
):
    site = tmp_path / "site"
    _distribution(site, "rmpbench-fp-demo", "0.1")
    monkeypatch.syspath_prepend(str(site))
    name = register_solver(_Plugin("fp-plugin"))
    monkeypatch.setitem(registry.PLUGINS, name, "rmpbench-fp-demo")  # as load_plugins sets it
    _, first = _inputs(["four_petals"], ["E47", name])
    _distribution(site, "rmpbench-fp-demo", "0.2")
    _, second = _inputs(["four_petals"], ["E47", name])
    assert first[f"solver {name}: code"] == "rmpbench-fp-demo 0.1"
    assert second[f"solver {name}: code"] == "rmpbench-fp-demo 0.2"
    assert fingerprint(first) != fingerprint(second)


def test_a_plug_in_module_without_a_distribution_is_fingerprinted_by_its_file(
    tmp_path, register_solver, monkeypatch
):
    module = tmp_path / "fp_loose_plugin.py"
    module.write_text("VERSION = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    name = register_solver(_Plugin("fp-loose"))
    monkeypatch.setitem(registry.PLUGINS, name, "fp_loose_plugin")  # an entry point's module
    _, first = _inputs(["four_petals"], ["E47", name])
    module.write_text("VERSION = 2\n")
    _, second = _inputs(["four_petals"], ["E47", name])
    code = f"solver {name}: code"
    assert hashlib.sha256(b"VERSION = 1\n").hexdigest() in first[code]
    assert hashlib.sha256(b"VERSION = 2\n").hexdigest() in second[code]
    assert fingerprint(first) != fingerprint(second)


def test_both_front_sets_are_in_the_fingerprint():
    """The front's two sets share the name "front": the PLPE tolerances were overwritten by
    the other solvers' presets, so a change of plpe_tol went unseen."""
    cfg, base = _inputs(["four_petals"], ["E47", "daqp"], front=True)
    fronts = [i for i, s in enumerate(cfg.case_sets) if s.name == "front"]
    assert len(fronts) == 2
    tols = cfg.case_sets[fronts[0]]
    assert all(p.as_dict().keys() == {"tol"} for p in tols.points)
    cfg.case_sets[fronts[0]] = replace(tols, points=(Point.of(tol=0.5),))
    other = fingerprint_inputs(cfg, cfg.sources())
    assert fingerprint(base) != fingerprint(other)
    assert any("tol=0.5" in line for line in differences(base, other))


def test_the_run_and_the_bench_put_each_solver_on_the_front_points_of_the_profile(monkeypatch):
    """One builder for the front's points: a run's front sets and the bench's front carry,
    for a PLPE method and for another solver, the points the profile's [front] names."""
    import tomllib

    from rmpbench.bench import front as bench
    from rmpbench.data import data_dir

    table = tomllib.loads((data_dir("solvers") / "run" / "default.toml").read_text())["front"]
    want = {
        "E47": [Point.of(tol=t) for t in table["plpe_tol"]],
        "daqp": [Point.of(preset=p) for p in table["presets"]],
    }
    options = {"out": "unused", "preset": "paper", "quick": False, "paper": False}
    cfg = run_config(["four_petals"], ["E47", "daqp"], front=True, **options)
    ran = {
        solver: list(s.points)
        for s in cfg.case_sets
        if s.name == "front"
        for solver in s.loop_solvers
    }
    assert ran == want
    # the bench: each solver's points, made one with the bench's preset as in a run
    monkeypatch.setattr(bench, "bench_stream", lambda _stream, solver, **_: {"solver": solver})
    rows = bench.bench_front(None, ["E47", "daqp"], table, cap=1, progress=lambda _: None)
    for solver, points in want.items():
        labels = dict.fromkeys(normalised(p, solver, bench.PRESET).label for p in points)
        assert [r["point"] for r in rows if r["solver"] == solver] == list(labels)


# ------------------------------------------------------------- xval_steps' point


def _hand_built_run(folder: Path, cases: list[Case], qps: int = 3) -> Path:
    """A run folder with one xval record per case, each with ``qps`` per-QP rows whose
    x_error is 10^-(index of the case)."""
    store = Store(folder)
    fp = store.open({"made": "by hand"}, config={"scenarios": []}, environment={})
    try:
        for i, case in enumerate(cases):
            row = {**case.fields(), "status": "ok", "tier": "compiled", "fingerprint": fp}
            arrays = {"k": np.arange(qps), "x_error": np.full(qps, 10.0**-i)}
            store.write_case(row, {steps_file(case): arrays})
    finally:
        store.close()
    return folder


def test_xval_steps_name_the_point_of_each_row(tmp_path):
    tols = (1e-2, 1e-4, 1e-6)
    cases = [Case(Kind.XVAL, "fps", "E47", point=Point.of(tol=t)) for t in tols]
    out = _hand_built_run(tmp_path / "run", cases)
    steps = xval_steps_table(out)
    assert len(steps) == 3 * len(tols)
    by_point = steps.groupby("point")["x_error"].agg(["size", "max"])
    for i, t in enumerate(tols):
        label = f"tol={t!r}"
        assert by_point.loc[label, "size"] == 3
        assert by_point.loc[label, "max"] == 10.0**-i  # each row is its own case's
    plain = _hand_built_run(tmp_path / "plain", [Case(Kind.XVAL, "fps", "E47")])
    assert xval_steps_table(plain)["point"].tolist() == ["", "", ""]


# ------------------------------------------------------ compare and a lost case


def test_compare_reports_a_main_set_case_lost_while_its_front_cases_remain(tmp_path, capsys):
    """The issue's reproduction on the committed reference: B loses daqp-compiled's closed
    loops and cross-validation at the run's own settings on the front's scenarios (where it
    keeps its preset=paper and preset=tight rows)."""
    a, b = tmp_path / "a", tmp_path / "b"
    for folder in (a, b):
        shutil.copytree(REFERENCE / "results", folder / "results")
        for name in ("settings.json", "environment.json", "config.json"):
            shutil.copy(REFERENCE / name, folder / name)
    xval = pd.read_parquet(a / "results" / "xval.parquet")
    mine = xval[xval.solver == "daqp-compiled"]
    front = sorted(set(mine.scenario[mine.point == "preset=paper"]))
    assert front, "the reference's front has daqp-compiled at preset=paper"
    # B's cases of daqp-compiled at the run's own settings on those scenarios are gone (a run
    # is read from its cases: the folder's records, else its results/cases table)
    cases = pd.read_parquet(b / "results" / "cases.parquet")
    point = cases.point.fillna("").astype(str)
    lost = (cases.solver == "daqp-compiled") & (point == "") & cases.scenario.isin(front)
    assert set(cases.kind[lost]) == {"track", "xval"}
    cases[~lost].to_parquet(b / "results" / "cases.parquet", index=False)
    (b / "results" / "cases.csv").unlink()
    capsys.readouterr()
    assert main(["compare", str(a), str(b), "--fail-on-regression"]) == 1
    printed = capsys.readouterr().out
    table = compare_runs(load_run(a), load_run(b))
    mine = table[table.solver == "daqp-compiled"]
    lost = mine[mine["flags"].str.contains("missing in B!", regex=False)]
    # compiled, python-api and its solver-internal clock, on each front scenario, at ""
    assert sorted(lost.scenario) == sorted(front * 3)
    assert set(lost.point) == {""} and lost.regression.all()
    kept = mine[mine.point != ""]
    assert len(kept) and not kept.regression.any()  # B's front rows stand in for nothing
    assert table.regression.sum() == len(lost)
    assert f"{len(lost)} regression(s)" in printed


# ------------------------------------------------- sweep --front on two scenarios


def test_sweep_front_runs_every_scenario_asked_for(tmp_path):
    from rmpbench.cli.running import _front_config

    a, b = tiny_toml(tmp_path, "a"), tiny_toml(tmp_path, "b")
    args = argparse.Namespace(scenarios=f"{a},{b}", solvers="E47,daqp", preset=None, jobs=1,
                              scheduler=None, worker_timeout=None)  # fmt: skip
    config = _front_config(args, str(tmp_path / "out"))
    assert config.kind == "front"
    cases = config.cases()
    for solver, point in (("E47", Point.of(tol=1e-6)), ("daqp", Point.of(preset="paper"))):
        where = {c.scenario for c in cases if c.kind == Kind.XVAL and c.solver == solver
                 and c.point == point}  # fmt: skip
        assert where == {"a", "b"}, (solver, point)


# --------------------------------------------------- the README's Python snippets


def _readme_snippets() -> list[str]:
    """The README's Python that uses rmpbench.results: code blocks and inline code."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    inline = re.findall(r"`([^`\n]*rmpbench\.results[^`\n]*)`", text)
    return [textwrap.dedent(s) for s in [*blocks, *inline] if "rmpbench.results" in s]


def test_the_readme_s_results_snippets_run_on_the_committed_reference(monkeypatch):
    assert not (REFERENCE / "cases").exists()  # the committed run: its tables, no records
    snippets = _readme_snippets()
    assert snippets, "the README shows rmpbench.results"
    monkeypatch.chdir(ROOT)
    for code in snippets:
        env = {"rmpbench": rmpbench}
        try:
            value = eval(compile(code, "README.md", "eval"), env)
        except SyntaxError:
            exec(compile(code, "README.md", "exec"), env)
            continue
        assert isinstance(value, pd.DataFrame) and len(value), code
    # the tables follow from results/cases as they did from the records: the run's own
    loaded = rmpbench.results.load(REFERENCE)
    for name in ("xval", "tracking", "timing", "drift", "cases"):
        stored = pd.read_parquet(REFERENCE / "results" / f"{name}.parquet")
        got = loaded[name]
        assert len(got) == len(stored), name
        cols = [c for c in ("scenario", "solver", "tier", "point", "success_rate",
                            "drift_norm", "median_s") if c in stored and c in got]  # fmt: skip
        pd.testing.assert_frame_equal(
            got[cols].reset_index(drop=True), stored[cols].reset_index(drop=True),
            check_dtype=False,
        )  # fmt: skip


def test_a_folder_with_neither_records_nor_tables_names_what_it_lacks(tmp_path):
    (tmp_path / "empty" / "results").mkdir(parents=True)
    with pytest.raises(ValueError, match=r"no readable case record under .*cases and no table"):
        rmpbench.results.load(tmp_path / "empty")
    settings_file = json.dumps({"fingerprint": "x", "settings": {}})
    (tmp_path / "empty" / "settings.json").write_text(settings_file)
    with pytest.raises(ValueError, match=r"results/cases\.parquet"):
        rmpbench.results.load(tmp_path / "empty")


def test_a_folder_of_the_old_key_format_still_loads_by_its_records_fields(tmp_path):
    """Tables read a record's scenario, solver and point, never its key: a folder written
    under the old keys (a scenario's "__" as it was) loads as it did."""
    store = Store(tmp_path / "old")
    fp = store.open({"made": "by hand"}, config={"scenarios": ["p__q", "p"]}, environment={})
    try:
        for scenario, solver, rate in (("p__q", "E47", 0.5), ("p", "daqp", 1.0)):
            key = f"xval__{scenario}__{solver}"  # the old format: names as they were
            row = {"key": key, "kind": "xval", "scenario": scenario, "solver": solver,
                   "tier": "compiled", "point": "", "status": "ok", "success_rate": rate,
                   "time_sgm": 1e-6, "fingerprint": fp}  # fmt: skip
            store.write_case(row, {f"steps/{key}.npz": {"k": np.arange(2)}})
    finally:
        store.close()
    xval = rmpbench.results.load(tmp_path / "old")["xval"].set_index(["scenario", "solver"])
    assert xval.loc[("p__q", "E47"), "success_rate"] == 0.5
    assert xval.loc[("p", "daqp"), "success_rate"] == 1.0

"""rmpbench sweep: the grid, the sweep file, the tidy table against direct closed loops,
figures, resume (issue 11, item 3)."""

from __future__ import annotations

import pandas as pd
import pytest

from rmpbench.bench import planar_scenario
from rmpbench.cli import main
from rmpbench.scenario import with_changes
from rmpbench.sweep import SweepSpec, load_sweep_file
from rmpbench.tracking import track

PLANAR = """\
[scenario]
description = "planar arm on a circle (as rmpbench.bench's scaling scenario)"
T = 2.0
tau = 0.01
lambda = 4.0

[robot]
name = "planar"
params = { n = 4 }

[path]
kind = "circle"
size = 0.1
plane = "xy"
"""


def test_a_sweep_file_gives_the_spec_and_its_errors_name_the_file(tmp_path):
    good = tmp_path / "s.toml"
    good.write_text('[sweep]\nsolvers = ["E47"]\nrepeats = 2\n[grid]\nkappa = [0, 10]\n')
    kw = load_sweep_file(good)
    spec = SweepSpec(scenarios=["four_petals"], **kw)
    assert len(spec.cases()) == 4 and spec.grid == {"kappa": [0.0, 10.0]}
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nsolver = ["E47"]\n')
    with pytest.raises(ValueError, match=r"bad\.toml: \[sweep\] has unknown key"):
        load_sweep_file(bad)
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"[grid]\n# caf\xe9\nlam = [1]\n")
    with pytest.raises(ValueError, match=r"latin\.toml: not UTF-8"):
        load_sweep_file(latin)


@pytest.fixture(scope="module")
def planar_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    toml = root / "planar.toml"
    toml.write_text(PLANAR)
    out = root / "out"
    args = ["sweep", "--scenarios", str(toml), "--solvers", "E47,daqp"]
    args += ["--grid", "robot.n=4,6", "--grid", "lam=0,4", "--out", str(out)]
    assert main(args) == 0
    return toml, out, args


@pytest.mark.slow
def test_the_sweep_table_has_a_row_per_case_and_the_values_of_direct_closed_loops(
    planar_sweep,
):
    _, out, _ = planar_sweep
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert len(table) == 2 * 2 * 2
    for col in ("robot.n", "lam", "scenario", "solver", "drift_norm", "host", "cpu"):
        assert col in table.columns, col
    assert table[["host", "cpu", "fingerprint", "rmpbench_version"]].notna().all().all()
    assert (table[table.solver == "daqp"].status == "ok").all()
    for _, row in table.iterrows():
        sc = with_changes(planar_scenario(int(row["robot.n"]), T=2.0, tau=0.01), lam=row.lam)
        direct = track(sc, row.solver).metrics()
        # E47 at preset paper may leave a step whose answer fails the KKT check: the same ones
        assert row.failed_steps == direct["failed_steps"]
        assert row.drift_norm == pytest.approx(direct["drift_norm"], rel=1e-9, abs=1e-15)
        assert row.max_position_error == pytest.approx(direct["max_position_error"], rel=1e-9)
        assert row.steps == 200
    # λ = 0 turns the drift-free criterion off: the drift is larger without it
    e47 = table[table.solver == "E47"].set_index(["robot.n", "lam"]).drift_norm
    for n in (4, 6):
        assert e47[(n, 0.0)] > e47[(n, 4.0)]
    for param in ("robot_n", "lam"):
        assert (out / "figures" / f"sweep_{param}.png").stat().st_size > 1000


@pytest.mark.slow
def test_a_sweep_resumes_and_refuses_another_grid(planar_sweep, capsys):
    _, out, args = planar_sweep
    before = {p.name: p.stat().st_mtime_ns for p in (out / "cases").glob("*.json")}
    assert main([*args, "--resume"]) == 0
    after = {p.name: p.stat().st_mtime_ns for p in (out / "cases").glob("*.json")}
    assert after == before  # nothing ran again
    assert main([*args[:-2], "--grid", "lam=0,4,8", "--out", str(out), "--resume"]) == 2
    assert "grid:" in capsys.readouterr().err


@pytest.mark.slow
def test_an_untimed_sweep_reports_no_times(tmp_path):
    out = tmp_path / "out"
    args = ["sweep", "--solvers", "E47", "--grid", "tau=0.02", "--untimed", "--out", str(out)]
    assert main(args) == 0
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert table.us_per_step.isna().all() and table.drift_norm.notna().all()


def test_sweep_usage_errors_exit_2(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "o")]) == 2
    assert "at least one parameter" in capsys.readouterr().err
    assert main(["sweep", "--grid", "moon=1", "--out", str(tmp_path / "o")]) == 2
    assert main(["sweep", "--grid", "preset=ultra", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()

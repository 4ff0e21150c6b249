"""Hostile input to ``rmpbench sweep``: each gets a clear error before any worker starts (and
nothing under --out), or a right answer (issue: trust, round three, items 5, 6, 10, 12, 14,
18, 19, 28)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import rmpbench
from rmpbench.cli import main
from rmpbench.scenario import scenario_source


def tiny(folder: Path, name: str = "fps") -> Path:
    """The four-petal scenario, 0.5 s long and 3 mm wide (500 steps)."""
    text = scenario_source("four_petals").data.decode()
    text = text.replace("T = 15.0", "T = 0.5").replace("size = 0.1 ", "size = 0.003 ")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def sweep(tmp_path: Path, *args: str) -> tuple[int, Path]:
    out = tmp_path / "out"
    return main(["sweep", "--jobs", "1", *args, "--out", str(out)]), out


def _refused(tmp_path, capsys, needle: str, *args: str) -> str:
    code, out = sweep(tmp_path, *args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert needle in err, err
    assert not out.exists(), "a refused sweep leaves nothing under --out"
    return err


def test_two_scenario_files_with_one_name_are_refused(tmp_path, capsys):  # item 5
    a, b = tiny(tmp_path / "a", "arm"), tiny(tmp_path / "b", "arm")
    _refused(tmp_path, capsys, "two scenarios named 'arm'", "--scenarios", f"{a},{b}",
             "--grid", "lam=0,1")  # fmt: skip


def test_a_grid_parameter_given_twice_is_refused(tmp_path, capsys):  # item 6
    _refused(tmp_path, capsys, "lam is given twice", "--grid", "lam=0,1", "--grid", "lam=2")


@pytest.mark.parametrize(
    ("grid", "needle"),
    [
        ("T=0,0.5", "scenario fps at T=0.0: "),  # item 10
        ("tau=nan", "tau = 'nan' is not a finite number"),  # item 10
        ("robot.n=4", "scenario fps at robot.n=4: "),  # item 10: puma560 has no n
        ("max_iter=1e400", "max_iter = '1e400' is not a finite number"),  # item 18
    ],
)
def test_an_invalid_grid_point_is_refused_before_any_worker(tmp_path, capsys, grid, needle):
    toml = tiny(tmp_path / "s")
    _refused(tmp_path, capsys, needle, "--jobs", "2", "--scenarios", str(toml), "--grid", grid)
    # item 28: the folder can then take the corrected sweep
    code, out = sweep(tmp_path, "--scenarios", str(toml), "--grid", "lam=0,4")
    assert code == 0 and (out / "results" / "sweep.parquet").is_file()


def test_a_solver_setting_some_solver_does_not_take_is_refused(tmp_path, capsys):  # item 18
    err = _refused(tmp_path, capsys, "tol is not a setting of daqp", "--solvers", "E47,daqp",
                   "--grid", "tol=1e-3")  # fmt: skip
    assert "E47" not in err.split("setting of")[1].split(";")[0]


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        ('timed = "yes"', "[sweep] timed = 'yes': 'yes' is not true or false"),  # item 12
        ('repeats = "two"', "[sweep] repeats = 'two': 'two' is not an integer"),  # item 19
        ('scenarios = "x.toml"', "(write scenarios = ['x.toml'])"),  # item 19
        ('solvers = "E47"', "[sweep] solvers = 'E47': not a list"),  # item 19
        (
            "case_time_limit = -1",
            "case_time_limit = -1: -1 is out of range; it must be a number > 0 [s]",
        ),  # 18
    ],
)
def test_sweep_file_values_of_the_wrong_type_name_the_key(tmp_path, capsys, line, needle):
    path = tmp_path / "sweep.toml"
    path.write_text(f"[sweep]\n{line}\n[grid]\nlam = [0, 4]\n")
    _refused(tmp_path, capsys, needle, "--file", str(path))


def test_a_grid_axis_that_is_not_a_list_names_it(tmp_path, capsys):  # item 19
    path = tmp_path / "sweep.toml"
    path.write_text("[grid]\nlam = 3\n")
    _refused(tmp_path, capsys, "grid: lam must be a list of values, got 3", "--file", str(path))


def test_a_huge_grid_value_gives_its_results_and_no_traceback(tmp_path, capsys):  # item 14
    toml = tiny(tmp_path / "s")
    code, out = sweep(tmp_path, "--scenarios", str(toml), "--grid", "lam=1e308,0")
    assert code == 0, capsys.readouterr().err
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert sorted(table["lam"]) == [0.0, 1e308]


class _Broken:
    """Returns no Solution: every closed loop of it ends in "error"."""

    name = "broken-contract"
    family = "plugin"

    def solve(self, qp, settings, warm_start=None):
        return None


def test_a_sweep_in_which_every_case_errored_exits_1(tmp_path, capsys):  # item 18
    rmpbench.register(_Broken(), replace=True)
    try:
        toml = tiny(tmp_path / "s")
        code, out = sweep(tmp_path, "--scenarios", str(toml), "--solvers", "broken-contract",
                          "--grid", "lam=0,4")  # fmt: skip
    finally:
        rmpbench.registry.unregister("broken-contract")
    assert code == 1
    assert "every case of the sweep failed" in capsys.readouterr().err
    table = pd.read_parquet(out / "results" / "sweep.parquet")
    assert (table.status == "error").all() and len(table) == 2

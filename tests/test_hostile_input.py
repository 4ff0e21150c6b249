"""Round four's hostile input (issue #28, items 13, 15-23): package data out of range,
names --solvers cannot select, c: items that name no library, interrupted table writes,
names and control characters in the report, a folder left by a run that never started,
help that must come from the data, and export into a run folder. No test here runs a case."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

import rmpbench
import rmpbench.data
from rmpbench.cli import main
from rmpbench.naming import NameRefused
from rmpbench.presets import _load_preset
from rmpbench.quick import quick
from rmpbench.registry import unregister

REAL = rmpbench.data.data_dir("solvers")


@pytest.fixture
def data(tmp_path, monkeypatch) -> Path:
    """A copy of the packaged solvers/ folder that every reader uses for the test (its
    scenarios/ the packaged ones); returns the copy's solvers/ folder."""
    root = tmp_path / "data"
    shutil.copytree(REAL, root / "solvers")
    (root / "scenarios").symlink_to(rmpbench.data.data_dir("scenarios"))
    monkeypatch.setattr(rmpbench.data, "_PACKAGE", root / "rmpbench")
    _load_preset.cache_clear()
    quick.cache_clear()
    yield root / "solvers"
    _load_preset.cache_clear()
    quick.cache_clear()


def set_key(path: Path, table: str, key: str, value: str) -> None:
    """Replace the line ``key = ...`` of ``[table]`` in the TOML file ``path``."""
    text = path.read_text()
    head = text.index(f"[{table}]\n")
    match = re.compile(rf"^{re.escape(key)} = .*$", re.M).search(text, head)
    assert match, f"no {key} in [{table}] of {path}"
    path.write_text(text[: match.start()] + f"{key} = {value}" + text[match.end() :])


def drop_table(path: Path, table: str) -> None:
    """Remove ``[table]`` and its lines (up to the next table) from ``path``."""
    text = path.read_text()
    start = text.index(f"[{table}]\n")
    end = text.find("\n[", start + 1)
    path.write_text(text[:start] + (text[end + 1 :] if end >= 0 else ""))


def _run_refused(tmp_path, capsys, *extra: str) -> str:
    """``rmpbench run`` that must stop before any case with exit status 2: its stderr."""
    out = tmp_path / "run"
    args = ["run", "--scenarios", "four_petals", "--solvers", "E47", "--jobs", "1"]
    assert main([*args, *extra, "--out", str(out)]) == 2
    assert not out.exists()  # refused before anything is written
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# ------------------------------------------------ items 13 and 23: package data checked


OUT_OF_RANGE = [
    # (file, table, key, value, what the message must say is valid)
    ("run/default.toml", "run", "case_time_limit", "0", "a number > 0 [s]"),
    ("run/quick.toml", "run", "case_time_limit", "-5.0", "a number > 0 [s]"),
    ("run/default.toml", "run", "verdict_success", "1.5", "a number in (0, 1]"),
    ("run/default.toml", "run", "verdict_success", "-1", "a number in (0, 1]"),
    ("run/default.toml", "run", "xval_stride", "0", "an integer ≥ 1"),
    ("run/default.toml", "run", "repeats", "0", "an integer ≥ 1"),
    ("run/default.toml", "paper", "repeats", "-1", "an integer ≥ 1"),
    ("run/default.toml", "run", "xval_budget", "inf", "a number > 0 [s]"),
    ("run/default.toml", "run", "track_families", '["plpe", "pipe"]', "one of c-abi"),
    ("run/default.toml", "front", "presets", '["paper", "nope"]', "one of high, paper, tight"),
    ("run/default.toml", "front", "plpe_tol", "[1e-3, 0.0]", "each item a number > 0"),
    ("run/default.toml", "run", "preset", '"nope"', "one of high, paper, tight"),
    ("run/quick.toml", "quick", "tau", "0", "a number > 0 [s]"),
    ("run/quick.toml", "quick", "tau", "-0.02", "a number > 0 [s]"),
    ("run/quick.toml", "quick", "min_steps", "0", "an integer ≥ 1"),
    ("high.toml", "preset", "success_tol", "-1", "a number > 0"),
    ("high.toml", "plpe", "max_iter", "0", "an integer ≥ 1"),
    ("paper.toml", "plpe", "tol", "0.0", "a number > 0"),
]


@pytest.mark.parametrize(("file", "table", "key", "value", "valid"), OUT_OF_RANGE)
def test_item13_23_a_value_out_of_range_names_file_key_value_and_range(
    data, tmp_path, capsys, file, table, key, value, valid
):
    path = data / file
    set_key(path, table, key, value)
    err = _run_refused(tmp_path, capsys, "--quick")
    assert str(path) in err
    assert f"[{table}] {key} = " in err
    assert valid in err


def test_item13_a_preset_without_plpe_is_named_where_the_profile_names_it(data, tmp_path, capsys):
    drop_table(data / "tight.toml", "plpe")
    err = _run_refused(tmp_path, capsys)
    assert f"{data / 'run' / 'default.toml'}: [front] presets names preset 'tight'" in err
    assert f"{data / 'tight.toml'}: missing table [plpe]" in err
    assert main(["list", "presets"]) == 2
    assert "missing table [plpe]" in capsys.readouterr().err


def test_item13_an_unknown_table_or_key_is_refused(data, tmp_path, capsys):
    path = data / "run" / "default.toml"
    text = path.read_text()
    path.write_text(text.replace("[front]", "[frnot]"))
    assert "unknown table(s) frnot; valid tables: run, paper, front" in _run_refused(
        tmp_path, capsys
    )
    path.write_text(text)
    path = data / "run" / "quick.toml"
    path.write_text(path.read_text().replace("min_steps = 20", "min_step = 20"))
    assert "[quick] has unknown key(s) min_step" in _run_refused(tmp_path, capsys, "--quick")


def test_item13_the_packaged_data_pass_their_checks():
    from rmpbench.presets import available_presets, load_preset
    from rmpbench.profile import load_profile

    for name in available_presets():
        preset = load_preset(name)
        assert preset.success_tol > 0 and preset.plpe["max_iter"] >= 1
    run = load_profile(quick=True).run
    assert run["case_time_limit"] == 60.0 and run["repeats"] == 1  # quick.toml over default
    assert quick().tau == 0.02


def test_item30_configuration_errors_are_typed_and_still_value_errors(data):
    from rmpbench.errors import ConfigError, RmpbenchError, SolverNotFound
    from rmpbench.profile import load_profile
    from rmpbench.registry import get_solver

    set_key(data / "run" / "default.toml", "run", "min_steps", "0")
    with pytest.raises(ConfigError) as info:
        load_profile()
    assert isinstance(info.value, ValueError) and isinstance(info.value, RmpbenchError)
    with pytest.raises(SolverNotFound, match="unknown solver 'nope'; valid solvers: 94LVI, E47"):
        get_solver("nope")


# ----------------------------------------------- item 18: names --solvers cannot select


class _Named:
    family = "plugin"

    def __init__(self, name: str) -> None:
        self.name = name

    def solve(self, qp, settings, warm_start=None):  # never called
        raise AssertionError


@pytest.mark.parametrize(
    ("name", "why"),
    [
        ("all", "--solvers takes 'all' for a group"),
        ("plpe", "--solvers takes 'plpe' for a group"),
        ("qp", "--solvers takes 'qp' for a group"),
        ("a,b", "it holds ',', the separator of --solvers' list"),
        ("c:evil", "--solvers reads c:PATH as a C-ABI library"),
    ],
)
def test_item18_a_name_solvers_cannot_select_is_refused_at_registration(name, why):
    with pytest.raises(NameRefused, match=re.escape(f"{name!r} cannot be used: {why}")):
        rmpbench.register(_Named(name))
    assert name not in rmpbench.available_solvers()


def test_item18_names_that_only_look_alike_are_registered():
    for name in ("allx", "qp-x", "call", "xc:y"):
        rmpbench.register(_Named(name))
        try:
            assert name in rmpbench.available_solvers()
        finally:
            unregister(name)


# ------------------------------------------------ item 17: c: items that name no library


def test_item17_a_bare_c_or_a_directory_is_not_reported_as_missing(tmp_path, capsys):
    assert main(["list", "solvers", "--solvers", "c:"]) == 2
    err = capsys.readouterr().err
    assert "'c:' names no library; write c:PATH[:PREFIX]" in err
    assert "does not exist" not in err
    assert main(["list", "solvers", "--solvers", f"c:{tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path} is a directory; name the shared library file in it" in err
    assert "does not exist" not in err


def test_item17_a_path_cut_at_a_comma_says_so(tmp_path, capsys):
    library = tmp_path / "a,b" / "libx.so"
    library.parent.mkdir()
    library.write_bytes(b"")
    err = _run_refused(tmp_path, capsys, "--solvers", f"c:{library},E47")
    assert f"c:{library}: a library path cannot hold a comma" in err
    assert f"it read c:{tmp_path / 'a'} and b/libx.so" in err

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


# ------------------------------------------------ package data checked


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
def test_a_value_out_of_range_names_file_key_value_and_range(
    data, tmp_path, capsys, file, table, key, value, valid
):
    path = data / file
    set_key(path, table, key, value)
    err = _run_refused(tmp_path, capsys, "--quick")
    assert str(path) in err
    assert f"[{table}] {key} = " in err
    assert valid in err


def test_a_preset_without_plpe_is_named_where_the_profile_names_it(data, tmp_path, capsys):
    drop_table(data / "tight.toml", "plpe")
    err = _run_refused(tmp_path, capsys)
    assert f"{data / 'run' / 'default.toml'}: [front] presets names preset 'tight'" in err
    assert f"{data / 'tight.toml'}: missing table [plpe]" in err
    assert main(["list", "presets"]) == 2
    assert "missing table [plpe]" in capsys.readouterr().err


def test_an_unknown_table_or_key_is_refused(data, tmp_path, capsys):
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


def test_the_packaged_data_pass_their_checks():
    from rmpbench.presets import available_presets, load_preset
    from rmpbench.run_config import load_profile

    for name in available_presets():
        preset = load_preset(name)
        assert preset.success_tol > 0 and preset.plpe["max_iter"] >= 1
    run = load_profile(quick=True).run
    assert run["case_time_limit"] == 60.0 and run["repeats"] == 1  # quick.toml over default
    assert quick().tau == 0.02


def test_configuration_errors_are_typed_and_still_value_errors(data):
    from rmpbench.errors import ConfigError, RmpbenchError, SolverNotFound
    from rmpbench.registry import get_solver
    from rmpbench.run_config import load_profile

    set_key(data / "run" / "default.toml", "run", "min_steps", "0")
    with pytest.raises(ConfigError) as info:
        load_profile()
    assert isinstance(info.value, ValueError) and isinstance(info.value, RmpbenchError)
    with pytest.raises(SolverNotFound, match="unknown solver 'nope'; valid solvers: 94LVI, E47"):
        get_solver("nope")


# ----------------------------------------------- names --solvers cannot select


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
def test_a_name_solvers_cannot_select_is_refused_at_registration(name, why):
    with pytest.raises(NameRefused, match=re.escape(f"{name!r} cannot be used: {why}")):
        rmpbench.register(_Named(name))
    assert name not in rmpbench.available_solvers()


def test_names_that_only_look_alike_are_registered():
    for name in ("allx", "qp-x", "call", "xc:y"):
        rmpbench.register(_Named(name))
        try:
            assert name in rmpbench.available_solvers()
        finally:
            unregister(name)


# ------------------------------------------------ c: items that name no library


def test_a_bare_c_or_a_directory_is_not_reported_as_missing(tmp_path, capsys):
    assert main(["list", "solvers", "--solvers", "c:"]) == 2
    err = capsys.readouterr().err
    assert "'c:' names no library; write c:PATH[:PREFIX]" in err
    assert "does not exist" not in err
    assert main(["list", "solvers", "--solvers", f"c:{tmp_path}"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path} is a directory; name the shared library file in it" in err
    assert "does not exist" not in err


def test_a_path_cut_at_a_comma_says_so(tmp_path, capsys):
    library = tmp_path / "a,b" / "libx.so"
    library.parent.mkdir()
    library.write_bytes(b"")
    err = _run_refused(tmp_path, capsys, "--solvers", f"c:{library},E47")
    assert f"c:{library}: a library path cannot hold a comma" in err
    assert f"it read c:{tmp_path / 'a'} and b/libx.so" in err


# ------------------------------------- names and messages in report.md and .html


def _shown(markdown: str) -> list[str]:
    """The text a browser shows for each paragraph, list item and table cell of
    ``markdown`` rendered as report.html renders it (raw HTML off)."""
    from html.parser import HTMLParser

    from rmpbench.report.html import _markdown

    class Text(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.blocks: list[str] = []
            self.tags: list[str] = []

        def handle_starttag(self, tag, attrs):
            self.tags.append(tag)
            if tag in ("p", "li", "td", "th"):
                self.blocks.append("")

        def handle_data(self, data):
            if self.blocks and data.strip("\n"):
                self.blocks[-1] += data

    parser = Text()
    page = _markdown().render(markdown)
    parser.feed(page)
    assert not set(parser.tags) - {"p", "li", "ul", "td", "th", "tr", "table", "thead",
                                   "tbody", "div", "code", "h2"}, page  # fmt: skip
    return parser.blocks


NASTY_NAMES = ["<b>bold</b>", "a`b", "``x", "*em* _u_ x_y", "a|b", "[l](http://x)", "&lt;",
               "x\\", "~~s~~", "1 < 2 & 3 > 2", "\x1b[31mred\x1b[0m"]  # fmt: skip


@pytest.mark.parametrize("name", NASTY_NAMES)
def test_a_name_is_shown_as_it_is_in_a_line_a_cell_and_a_code_span(name):
    import pandas as pd

    from rmpbench.report.markdown import _md
    from rmpbench.text import md_code, md_text

    expected = name.replace("\x1b[31m", "").replace("\x1b[0m", "")
    line, code = _shown(f"- on the stream only: {md_text(name)}\n- the fastest is {md_code(name)}")
    assert line == f"on the stream only: {expected}"
    assert code == f"the fastest is {expected}"
    cells = _shown(_md(pd.DataFrame({"solver": [name], "t": [1.0]}), drop=()))
    assert cells == ["solver", "t", expected, "1"]


def test_the_settings_line_escapes_the_solver_names():
    from types import SimpleNamespace

    from rmpbench.report.markdown import _settings

    env = {"date": "2026-12-20", "cpu": "cpu", "cores": 2, "python": "3", "platform": "p",
           "packages": {}}  # fmt: skip
    config = {"preset": "high", "repeats": 1, "backend_repeats": 1, "xval_stride": 5,
              "case_time_limit": 60.0, "solvers": ["<i>x</i>", "a`b"], "sgm_shift": 1e-5,
              "sgm_fail_time": 0.1}  # fmt: skip
    text = _settings(SimpleNamespace(config=config, env=env, tracked=["<i>x</i>"]))
    assert "<i>" not in text
    blocks = _shown(text)
    assert "solvers in closed loop: <i>x</i>; on the stream only: a`b" in blocks


def test_ansi_escapes_leave_the_messages_of_every_table(tmp_path):
    import pandas as pd

    from rmpbench.report.markdown import _strip_messages
    from rmpbench.results import write_results

    red = "\x1b[1;31mdiverged\x1b[0m at step 3\x07 \u202eevil"
    tables = {"xval": pd.DataFrame({"solver": ["s"], "message": [red], "n": [1]}),
              "cases": pd.DataFrame()}  # fmt: skip
    _strip_messages(tables)
    write_results(tmp_path, tables)
    written = (tmp_path / "results" / "xval.csv").read_text()
    assert "diverged at step 3 evil" in written
    assert "\x1b" not in written and "\x07" not in written and "\u202e" not in written


# --------------------------------- a folder left by a run that never ran a case


def test_a_folder_with_settings_but_no_record_takes_other_settings(tmp_path):
    import numpy as np

    from rmpbench.store import Store, StoreError

    first = {"run quick": True, "run xval_stride": 5}
    second = {"run quick": False, "run xval_stride": 10}
    store = Store(tmp_path / "out")
    store.open(first, config={}, environment={})  # as a run whose scheduler is unreachable
    store.close()
    fp = store.open(second, config={}, environment={})  # the corrected run
    try:
        assert Store(tmp_path / "out").stored_settings()["settings"] == second
        store.write_case({"key": "k", "kind": "track", "status": "ok", "fingerprint": fp},
                         {"steps/k.npz": {"x": np.arange(3.0)}})  # fmt: skip
    finally:
        store.close()
    with pytest.raises(StoreError, match="holds results of other settings") as info:
        store.open(first, config={}, environment={})  # a record now: refused
    assert "run quick: False there, True here" in str(info.value)


# ------------------------------- SIGTERM while the tables of a run are written


def _terminated_while_writing(*args, **kwargs):
    """A table writer that receives SIGTERM half way (as from `kill`); without a handler
    SIGTERM would end the test process, so that case fails here instead."""
    import signal

    handler = signal.getsignal(signal.SIGTERM)
    assert handler not in (signal.SIG_DFL, signal.SIG_IGN, None), "SIGTERM would kill, unsaid"
    signal.raise_signal(signal.SIGTERM)
    raise AssertionError("SIGTERM did not stop the writer")  # pragma: no cover


@pytest.mark.parametrize(
    ("command", "module", "writer"),
    [
        (["sweep", "--front"], "rmpbench.report.sweep", "write_sweep_results"),
        (["run", "--quick"], "rmpbench.report", "write_report"),
    ],
)
def test_sigterm_while_the_tables_are_written_gives_the_resume_hint(
    tmp_path, capsys, monkeypatch, command, module, writer
):
    import importlib
    import signal

    import rmpbench.cli.running as running

    monkeypatch.setattr(running, "_execute", lambda *a: True)  # every case stored
    monkeypatch.setattr(importlib.import_module(module), writer, _terminated_while_writing)
    before = signal.getsignal(signal.SIGTERM)
    out = tmp_path / "out"
    args = [*command, "--scenarios", "four_petals", "--solvers", "E47", "--jobs", "1"]
    assert main([*args, "--out", str(out)]) == running.EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert f"interrupted while writing the tables: every case is stored in {out}" in err
    hint = " ".join(["rmpbench", *args, "--out", str(out), "--resume"])
    assert hint in err
    assert signal.getsignal(signal.SIGTERM) is before


# ------------------------------------------------- compare on a sweep folder


def test_compare_on_a_sweep_folder_says_it_takes_run_folders(tmp_path, capsys):
    from rmpbench.store import Store

    sweep = tmp_path / "sweep"
    store = Store(sweep)
    store.open({"kind": "sweep", "grid": {"lam": [0.0, 2.0]}}, config={}, environment={})
    store.close()
    for a, b in ((sweep, tmp_path / "other"), (tmp_path / "other", sweep)):
        assert main(["compare", str(a), str(b)]) == 2
        err = capsys.readouterr().err
        assert f"{sweep} is a sweep folder (`rmpbench sweep`); compare takes run folders" in err
        assert "results/sweep.parquet" in err
        assert "rmpbench report" not in err  # it cannot make a run's tables of a sweep


# ------------------------------------------------ help that comes from the data


def _help(capsys, *command: str) -> str:
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_the_help_states_the_quick_step_and_repeats_of_the_data(data, capsys):
    set_key(data / "run" / "quick.toml", "quick", "tau", "0.05")
    set_key(data / "run" / "default.toml", "run", "repeats", "7")
    set_key(data / "high.toml", "preset", "success_tol", "3e-7")
    for command in ("run", "analyze", "bench", "export"):
        text = _help(capsys, command)
        assert "(τ = 50 ms)" in text, command
        assert "20 ms" not in text and "10 ms" not in text, command
    text = _help(capsys, "run")
    assert "7 in the compiled tier and 1 in the python-api tier" in text
    assert "high: ‖x − x*‖∞ ≤ 3e-07" in text


def test_the_commands_quick_toml_names_take_quick(capsys):
    text = (REAL / "run" / "quick.toml").read_text()
    named = re.search(r"`--quick` \(rmpbench ([^)]*)\)", text).group(1)
    commands = [c.strip() for c in named.split(",")]
    assert commands == ["run", "export", "analyze", "bench"]
    for command in ["sweep", *commands]:
        takes = "--quick" in _help(capsys, command)
        assert takes == (command in commands), command


# ---------------------------------------------------- export into a run folder


def test_export_into_a_run_folder_is_refused_and_writes_nothing(tmp_path, capsys):
    from rmpbench.store import Store

    run = tmp_path / "run"
    store = Store(run)
    store.open({"kind": "run"}, config={}, environment={})
    store.close()
    before = sorted(p.relative_to(run) for p in run.rglob("*"))
    assert main(["export", "--scenarios", "four_petals", "--out", str(run)]) == 2
    err = capsys.readouterr().err
    assert f"out: {run} is the folder of a run or sweep (it holds cases and settings.json)" in err
    assert f"--out {run / 'qpbenchmark'}" in err
    assert sorted(p.relative_to(run) for p in run.rglob("*")) == before
    assert "a run's or sweep's folder is refused" in _help(capsys, "export")


@pytest.mark.parametrize(
    ("key", "value", "valid"),
    [
        ("stress_stride", "0", "an integer ≥ 1"),
        ("accuracy_taus", "[0.01, -0.001]", "each item a number > 0 [s]"),
        ("lambdas", "[-1.0]", "each item a number ≥ 0"),
        ("paper_paths", '["four_petals", "nope"]', "one of five_star"),
    ],
)
def test_analysis_toml_values_are_checked_when_read(data, key, value, valid):
    from rmpbench.analysis import analysis_plan
    from rmpbench.errors import ConfigError

    path = data / "run" / "analysis.toml"
    set_key(path, "quick", key, value)
    with pytest.raises(ConfigError) as info:
        analysis_plan(quick=True)
    assert f"{path}: [quick] {key} = " in str(info.value) and valid in str(info.value)
    assert analysis_plan(quick=False)  # the other table is untouched


_SELECTOR_PLUGINS = """
class Named:
    family = "plugin"

    def __init__(self, name):
        self.name = name

    def solve(self, qp, settings, warm_start=None):
        raise AssertionError


def all_():
    return Named("all")


def comma():
    return Named("a,b")


def c_prefix():
    return Named("c:evil")
"""


def test_plugins_named_like_a_selector_are_listed_with_the_reason(tmp_path):
    import os
    import subprocess
    import sys

    site = tmp_path / "site"
    site.mkdir()
    (site / "rmpbench_selectors.py").write_text(_SELECTOR_PLUGINS)
    info = site / "rmpbench_selectors-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: rmpbench-selectors\nVersion: 0.1\n"
    )
    (info / "entry_points.txt").write_text(
        "[rmpbench.solvers]\nsel-all = rmpbench_selectors:all_\n"
        "sel-comma = rmpbench_selectors:comma\nsel-cprefix = rmpbench_selectors:c_prefix\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), *sys.path]))
    listing = subprocess.run([sys.executable, "-m", "rmpbench.cli", "list", "solvers"],
                             capture_output=True, text=True, env=env, check=False)  # fmt: skip
    assert listing.returncode == 0, listing.stderr[-2000:]
    lines = listing.stdout.splitlines()
    for entry, why in (
        ("sel-all", "--solvers takes 'all' for a group"),
        ("sel-comma", "the separator of --solvers' list"),
        ("sel-cprefix", "--solvers reads c:PATH as a C-ABI library"),
    ):
        line = next(x for x in lines if x.split()[:1] == [entry])
        assert "not available" in line and why in line, line
    assert not any(x.split()[0] in ("all", "a,b", "c:evil") for x in lines if x.strip())


def test_a_backend_setting_out_of_range_is_refused_before_any_case(data, tmp_path, capsys):
    path = data / "high.toml"
    text = path.read_text()
    start = text.index("[backends.osqp-compiled]")
    path.write_text(text[:start] + text[start:].replace("eps_abs = 1e-9", "eps_abs = -1e-9", 1))
    err = _run_refused(tmp_path, capsys, "--solvers", "osqp-compiled", "--no-front")
    assert "preset 'high', [backends.osqp-compiled]: osqp-compiled: setting 'eps_abs'" in err
    assert "-1e-09" in err

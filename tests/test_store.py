"""The results store: settings fingerprint, paths, damaged files, unwritable folders, CLI errors
(issue 10, items 1, 2, 3, 5 (--quick) and 8 (command line))."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rmpbench.cli import main
from rmpbench.fingerprint import fingerprint_inputs
from rmpbench.run_config import run_config
from rmpbench.scenario import load_scenario, scenario_source
from rmpbench.store import Store, differences, fingerprint
from rmpbench.tracking import track

SOLVERS = "E47,daqp"


def short_toml(folder: Path, name: str = "short", T: float = 3.0) -> Path:
    """A copy of the packaged four-petal scenario, shorter and smaller in proportion (the
    paper's end-effector speed), as a file."""
    text = scenario_source("four_petals").data.decode()
    text = text.replace("T = 15.0", f"T = {T}").replace("size = 0.1 ", f"size = {0.1 * T / 15} ")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` with its size and mtime (ns)."""
    return {
        str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def run_args(scenario: Path | str, out: Path, *extra: str) -> list[str]:
    return [
        "run", "--scenarios", str(scenario), "--solvers", SOLVERS, "--out", str(out),
        "--preset", "paper", "--no-front", *extra,
    ]  # fmt: skip


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished --quick run of a 3-s scenario given by path, with E47 and daqp."""
    root = tmp_path_factory.mktemp("store")
    toml = short_toml(root / "scen")
    out = root / "run"
    assert main(run_args(toml, out, "--quick")) == 0
    return toml, out


def _copy(small_run, tmp_path) -> tuple[Path, Path]:
    toml, out = small_run
    dst = tmp_path / "run"
    shutil.copytree(out, dst)
    return toml, dst


def _stable_tables(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    tr = pd.read_parquet(out / "results" / "tracking.parquet")
    xv = pd.read_parquet(out / "results" / "xval.parquet")
    return (
        tr[["scenario", "solver", "tier", "drift_norm", "max_position_error", "iterations_mean"]],
        xv[["scenario", "solver", "success_rate", "x_error_worst", "violation_worst"]],
    )


# ---------------------------------------------------------------- item 1: the fingerprint


def _settings(**kw):
    """The fingerprint inputs of a quick run (E47 and daqp on four_petals unless ``kw``
    changes them; ``settings``: case settings to change)."""
    from dataclasses import replace

    cfg = run_config(
        kw.pop("scenarios", ["four_petals"]),
        kw.pop("solvers", ["E47", "daqp"]),
        out="unused",
        preset=kw.pop("preset", "paper"),
        quick=kw.pop("quick", True),
        repeats=kw.pop("repeats", None),
        paper=False,
        front=False,
    )
    cfg.settings = replace(cfg.settings, **kw.pop("settings", {}))
    assert not kw, kw
    return fingerprint_inputs(cfg, cfg.sources())


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"preset": "high"}, "preset: 'paper' there, 'high' here"),
        ({"repeats": 3}, "set run: repeats: 1 there, 3 here"),
        ({"quick": False}, "scenario four_petals: tau: 0.02 there, 0.001 here"),
        ({"settings": {"xval_stride": 3}}, "run xval_stride: 5 there, 3 here"),
        (
            {"solvers": ["E47"]},
            "set run: solvers on the stream: ['E47', 'daqp'] there, ['E47'] here",
        ),
    ],
)
def test_the_fingerprint_changes_with_each_setting_and_names_it(change, named):
    base, other = _settings(), _settings(**change)
    assert fingerprint(base) != fingerprint(other)
    assert named in differences(base, other)


def test_the_fingerprint_covers_scenario_contents_and_its_coefficients(tmp_path):
    a = short_toml(tmp_path / "a", "s")
    sa = _settings(scenarios=[str(a)])
    # the same values with a comment added: the file's hash changes
    a.write_text(a.read_text() + "# a comment\n")
    sb = _settings(scenarios=[str(a)])
    assert "scenario s: file sha256" in differences(sa, sb)[0]
    for key, value, shown in (
        ("lambda", 2.0, "lambda"),
        ("kappa", 1.0, "kappa"),
        ("nu", 3.0, "nu"),
    ):
        c = short_toml(tmp_path / key, "s")
        text = c.read_text()
        text = (
            text.replace("lambda = 4.0", f"lambda = {value}")
            if key == "lambda"
            else text.replace("kappa = 0.0", f"kappa = {value}")
            if key == "kappa"
            else text.replace("[scenario]\n", f"[scenario]\nnu = {value}\n")
        )
        c.write_text(text)
        diff = differences(sa, _settings(scenarios=[str(c)]))
        assert any(line.startswith(f"scenario s: {shown}:") for line in diff), (key, diff)


def test_the_fingerprint_covers_package_versions(monkeypatch):
    import rmpbench.environment as environment

    base = _settings()
    versions = dict(environment.package_versions())
    versions["numpy"] = "0.0.1"
    monkeypatch.setattr(environment, "package_versions", lambda: versions)
    other = _settings()
    assert any(d.startswith("version numpy:") for d in differences(base, other))


@pytest.mark.slow
def test_every_record_carries_the_fingerprint_of_the_folder(small_run):
    _, out = small_run
    stored = json.loads((out / "settings.json").read_text())
    records = Store(out).records()
    assert records and {r["fingerprint"] for r in records} == {stored["fingerprint"]}
    assert stored["fingerprint"] == fingerprint(stored["settings"])


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--quick", "--preset", "high", "--resume"], "preset: 'paper' there, 'high' here"),
        (["--resume"], "run quick: True there, False here"),
        (["--quick", "--repeats", "2"], "set run: repeats: 1 there, 2 here"),
    ],
)
@pytest.mark.slow
def test_other_settings_are_refused_with_exit_2_naming_them_folder_untouched(
    small_run, tmp_path, capsys, extra, named
):
    toml, out = _copy(small_run, tmp_path)
    before = snapshot(out)
    assert main(run_args(toml, out, *extra)) == 2
    err = capsys.readouterr().err
    assert named in err and "use a new --out" in err
    assert snapshot(out) == before


@pytest.mark.slow
def test_records_without_a_fingerprint_are_refused(small_run, tmp_path, capsys):
    toml, out = _copy(small_run, tmp_path)
    (out / "settings.json").unlink()
    rec = out / "cases" / "stream__short.json"
    row = json.loads(rec.read_text())
    del row["fingerprint"]
    rec.write_text(json.dumps(row))
    before = snapshot(out)
    assert main(run_args(toml, out, "--quick", "--resume")) == 2
    assert "older rmpbench" in capsys.readouterr().err
    assert snapshot(out) == before


# ------------------------------------------------------------------------- item 2: paths


@pytest.mark.slow
def test_scenarios_by_path_in_subfolders_with_odd_names_run_and_write_only_into_out(
    tmp_path, monkeypatch
):
    odd = short_toml(tmp_path / "in put" / "deep", "my__odd name", T=2.0)
    rel_dir = tmp_path / "rel"
    short_toml(rel_dir / "sub", "plain", T=2.0)
    monkeypatch.chdir(rel_dir)
    before = snapshot(tmp_path)
    out = tmp_path / "out"
    args = ["run", "--scenarios", f"{odd},sub/plain.toml", "--solvers", "E47", "--quick"]
    args += ["--preset", "paper", "--no-front"]
    assert main([*args, "--out", str(out)]) == 0
    after = {k: v for k, v in snapshot(tmp_path).items() if not k.startswith("out/")}
    assert after == before  # nothing written beside the scenario files
    keys = {p.stem for p in (out / "cases").glob("*.json")}
    # a name's "__" is written %5F%5F in keys: the key's parts stay apart (issue 28, item 7)
    odd_key = "my%5F%5Fodd name"
    assert {f"stream__{odd_key}", "stream__plain", f"xval__{odd_key}__E47"} <= keys
    steps = pd.read_parquet(out / "results" / "xval_steps.parquet")
    assert set(steps.scenario) == {"my__odd name", "plain"}
    assert set(steps.solver) == {"E47"}
    # the report's drift equals a direct closed loop of the same file at τ = 20 ms
    tr = pd.read_parquet(out / "results" / "tracking.parquet")
    row = tr[(tr.scenario == "my__odd name") & (tr.tier == "compiled")].iloc[0]
    direct = track(load_scenario(odd, tau=0.02), "E47").metrics()
    assert row.drift_norm == pytest.approx(direct["drift_norm"], rel=1e-12)


def test_two_files_with_one_name_are_a_usage_error(tmp_path, capsys):
    a = short_toml(tmp_path / "a", "same")
    b = short_toml(tmp_path / "b", "same", T=2.0)
    assert main(["run", "--scenarios", f"{a},{b}", "--out", str(tmp_path / "o")]) == 2
    assert "two scenarios named 'same'" in capsys.readouterr().err


# ------------------------------------------------------- item 3: the store survives anything


@pytest.mark.slow
def test_leftover_temporary_files_never_count_and_are_cleaned_at_start(small_run, tmp_path):
    toml, out = _copy(small_run, tmp_path)
    junk = [
        out / "steps" / ".tmp-0123.partial",
        out / "steps" / "short__phantom__compiled.tmp4242.npz",  # an older rmpbench's name
        out / "cases" / "track__short__E47__compiled__r0.json.tmp77",
        out / "streams" / "short.tmp99.npz",
    ]
    for path in junk:
        path.write_bytes(b"PK\x03\x04 half a file")
    assert main(["report", str(out)]) == 0
    tracking = pd.read_parquet(out / "results" / "tracking.parquet")
    assert "phantom" not in set(tracking.solver)
    assert main(run_args(toml, out, "--quick", "--resume")) == 0
    assert not any(p.exists() for p in junk)


@pytest.mark.slow
def test_a_truncated_record_is_missing_with_a_warning_and_rerun(small_run, tmp_path, capsys):
    toml, out = _copy(small_run, tmp_path)
    expected = _stable_tables(out)
    rec = out / "cases" / "track__short__E47__compiled__r0.json"
    rec.write_bytes(rec.read_bytes()[:40])
    assert main(["report", str(out)]) == 0
    assert f"{rec}: unreadable case record" in capsys.readouterr().err
    assert main(run_args(toml, out, "--quick", "--resume")) == 0
    err = capsys.readouterr().err
    assert str(rec) in err
    assert json.loads(rec.read_text())["status"] == "ok"
    for a, b in zip(expected, _stable_tables(out), strict=True):
        pd.testing.assert_frame_equal(a, b)


@pytest.mark.slow
def test_truncated_arrays_make_their_case_missing_and_rerun(small_run, tmp_path, capsys):
    toml, out = _copy(small_run, tmp_path)
    stream = out / "streams" / "short.npz"
    steps = out / "steps" / "track__short__daqp__python-api.npz"
    for path in (stream, steps):
        path.write_bytes(path.read_bytes()[:100])
    assert main(run_args(toml, out, "--quick", "--resume")) == 0
    err = capsys.readouterr().err
    assert str(stream) in err and str(steps) in err
    with np.load(stream) as data:
        assert data["x_ref"].shape[0] == 30  # 150 steps at stride 5
    with np.load(steps) as data:
        assert data["theta"].shape == (151, 6)


@pytest.mark.slow
def test_cases_that_ended_in_error_are_retried_on_resume(small_run, tmp_path):
    toml, out = _copy(small_run, tmp_path)
    rec = out / "cases" / "xval__short__daqp.json"
    row = json.loads(rec.read_text())
    row.update(status="error", message="RuntimeError: made up")
    rec.write_text(json.dumps(row))
    assert main(run_args(toml, out, "--quick", "--resume")) == 0
    again = json.loads(rec.read_text())
    assert again["status"] == "ok" and again["success_rate"] == 1.0


@pytest.mark.slow
def test_a_read_only_folder_exits_2_with_a_message(small_run, tmp_path, capsys, monkeypatch):
    toml, out = _copy(small_run, tmp_path)
    for path in [out, *out.rglob("*")]:
        if path.is_dir():
            path.chmod(0o555)
    if os.geteuid() == 0:  # root ignores permissions: have the kernel's answer given
        real_open = os.open

        def refuse(path, flags, *a, **kw):
            if str(path).startswith(str(out)) and flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
                raise PermissionError(errno.EACCES, "Permission denied", str(path))
            return real_open(path, flags, *a, **kw)

        monkeypatch.setattr(os, "open", refuse)
    try:
        assert main(run_args(toml, out, "--quick", "--resume")) == 2
    finally:
        for path in [out, *out.rglob("*")]:
            if path.is_dir():
                path.chmod(0o755)
    err = capsys.readouterr().err
    assert "rmpbench: error: cannot write" in err and "permission denied" in err


@pytest.mark.slow
def test_a_full_disk_exits_2_with_a_message(small_run, tmp_path, capsys, monkeypatch):
    toml, out = _copy(small_run, tmp_path)

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    assert main(run_args(toml, out, "--quick", "--resume")) == 2
    assert "the disk is full" in capsys.readouterr().err
    assert not list(out.rglob(".tmp-*"))


@pytest.mark.slow
def test_a_folder_in_use_is_refused(small_run, tmp_path, capsys):
    toml, out = _copy(small_run, tmp_path)
    other = Store(out)
    other._acquire()
    try:
        assert main(run_args(toml, out, "--quick", "--resume")) == 2
    finally:
        other.close()
    assert "in use by another rmpbench process" in capsys.readouterr().err


# --------------------------------------------------------- item 5 (--quick) and 8 (the CLI)


@pytest.mark.slow
def test_quick_never_gives_a_scenario_without_steps(tmp_path):
    toml = short_toml(tmp_path, "brief", T=0.015)
    cfg = run_config([str(toml)], ["E47"], out="unused", quick=True, paper=False, front=False)
    sc = cfg.settings.scenario(cfg.sources()["brief"])
    assert sc.steps == 15 and sc.tau == pytest.approx(0.001)  # its own τ: T / 20 is finer
    out = tmp_path / "out"
    args = ["run", "--scenarios", str(toml), "--solvers", "E47", "--quick", "--out", str(out)]
    args += ["--preset", "paper", "--no-front"]
    assert main(args) == 0
    row = pd.read_parquet(out / "results" / "tracking.parquet").iloc[0]
    direct = track(load_scenario(toml), "E47").metrics()
    assert row.drift_norm == pytest.approx(direct["drift_norm"], rel=1e-12)
    assert row.drift_norm > 0


@pytest.mark.parametrize("args", [["--solvers", ""], ["--scenarios", ""], ["--solvers", " , "]])
def test_empty_solver_or_scenario_lists_exit_2(args, tmp_path, capsys):
    assert main(["run", *args, "--out", str(tmp_path / "o")]) == 2
    assert "no " in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_report_on_a_folder_without_cases_exits_2(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    (tmp_path / "cases").mkdir()
    assert main(["report", str(tmp_path)]) == 2
    (tmp_path / "cases" / "stream__x.json").write_text('{"key": "stream__x", "ki')
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds no run" in err and "holds no finished case" in err


def test_a_non_utf8_scenario_file_is_named(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes('[scenario]\ndescription = "caf\xe9"\n'.encode("latin-1"))
    assert main(["run", "--scenarios", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "not UTF-8" in err
    with pytest.raises(ValueError, match=r"latin1\.toml: not UTF-8"):
        load_scenario(bad)

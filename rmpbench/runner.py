"""The case matrix of a run, its isolation of failures, the results store and resume.

A run is a list of independent cases:

- ``stream``: the subproblem stream of a scenario with its verified optima (needed by xval);
- ``track``: one closed-loop run of a scenario with a solver (repeated for timing);
- ``xval``: a solver on the identical subproblem stream, every answer compared with x*.

Each finished case is written at once as one JSON file under ``cases/`` (written to a
temporary name, then renamed: a killed run never leaves a half-written case), its per-step
data as an .npz under ``steps/``. ``resume`` skips cases whose JSON exists. A case that raises
is recorded with status "error" and its message; the run goes on.
"""

from __future__ import annotations

import json
import os
import time
import tomllib
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench.data import data_dir
from rmpbench.metrics import percentiles, shifted_geometric_mean
from rmpbench.plpe.methods import METHODS
from rmpbench.presets import load_preset
from rmpbench.reference import compare_to_optimum
from rmpbench.registry import get_solver, solve_qp
from rmpbench.scenario import load_scenario, with_changes
from rmpbench.simulate import SubproblemStream, subproblems, track

_RUN_KEYS = {
    "repeats": int,
    "backend_repeats": int,
    "track_families": list,
    "xval_stride": int,
    "case_time_limit": float,
    "sgm_shift": float,
    "sgm_fail_time": float,
    "tau": float,
}


def load_run_settings(name: str = "default") -> dict[str, Any]:
    """Read solvers/run/<name>.toml (the run's own settings)."""
    path = data_dir("solvers") / "run" / f"{name}.toml"
    with path.open("rb") as fh:
        raw = tomllib.load(fh).get("run", {})
    unknown = set(raw) - set(_RUN_KEYS)
    if unknown:
        raise ValueError(f"{path}: [run] has unknown keys {sorted(unknown)}")
    return {k: _RUN_KEYS[k](v) for k, v in raw.items()}


@dataclass(frozen=True)
class Case:
    """One unit of work; ``key`` names its result file."""

    kind: str
    scenario: str
    solver: str = ""
    repeat: int = 0

    @property
    def key(self) -> str:
        if self.kind == "stream":
            return f"stream__{self.scenario}"
        if self.kind == "xval":
            return f"xval__{self.scenario}__{self.solver}"
        return f"track__{self.scenario}__{self.solver}__r{self.repeat}"


@dataclass
class RunConfig:
    """Everything a run needs, stored with its results."""

    scenarios: list[str]
    solvers: list[str]
    preset: str = "paper"
    out: str = "reports/latest"
    repeats: int = 5
    backend_repeats: int = 1
    track_solvers: list[str] = field(default_factory=list)
    xval_stride: int = 10
    case_time_limit: float = 120.0
    sgm_shift: float = 1e-5
    sgm_fail_time: float = 1e-1
    tau: float | None = None
    jobs: int = 1
    quick: bool = False

    def cases(self) -> list[Case]:
        """The case matrix: streams first, then closed loops, then cross-validation."""
        out = [Case("stream", s) for s in self.scenarios]
        for s in self.scenarios:
            for solver in self.track_solvers:
                reps = self.repeats if solver in METHODS else self.backend_repeats
                out += [Case("track", s, solver, r) for r in range(reps)]
        out += [Case("xval", s, solver) for s in self.scenarios for solver in self.solvers]
        return out


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _save_npz_atomic(path: Path, **arrays) -> None:
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def _scenario(config: RunConfig, name: str):
    sc = load_scenario(name)
    if config.tau is not None:
        sc = with_changes(sc, tau=config.tau)
    return sc


def _run_stream(config: RunConfig, case: Case, out: Path) -> dict:
    sc = _scenario(config, case.scenario)
    start = time.perf_counter()
    stream = subproblems(sc, stride=config.xval_stride)
    path = out / "streams" / f"{case.scenario}.npz"
    tmp = path.with_name(path.stem + f".tmp{os.getpid()}.npz")
    stream.save(tmp)
    os.replace(tmp, path)
    return {
        "status": "ok",
        "problems": len(stream),
        "active_fraction": stream.active_fraction,
        "seconds": time.perf_counter() - start,
    }


def _run_track(config: RunConfig, case: Case, out: Path) -> dict:
    sc = _scenario(config, case.scenario)
    if case.solver in METHODS:
        # compile (or load from numba's cache) outside the timed loop
        short = with_changes(sc, T=20 * sc.tau)
        track(short, case.solver, preset=config.preset, max_iter=1)
        track(short, case.solver, preset=config.preset, max_iter=1, record_times=True)
    tr = track(sc, case.solver, preset=config.preset, time_limit=config.case_time_limit)
    row = {k: v for k, v in tr.metrics().items() if k != "drift"}
    if case.solver in METHODS and case.repeat == 0:
        # per-step latency from a second, timed pass (the timed pass carries a small timer
        # overhead, so the trajectory's total time above comes from the untimed pass)
        timed = track(sc, case.solver, preset=config.preset, record_times=True)
        tr.step_time = timed.step_time
    lat = percentiles(tr.step_time)
    row.update({f"latency_{k}": v for k, v in lat.items()})
    row["status"] = (
        "time_limit" if "time limit" in tr.message else ("failed" if tr.failed else "ok")
    )
    row["message"] = tr.message
    row["steps"] = sc.steps
    if case.repeat == 0:
        _save_npz_atomic(
            out / "steps" / f"{case.scenario}__{case.solver}.npz",
            t=tr.t,
            theta=tr.theta,
            theta_dot=tr.theta_dot,
            r_desired=tr.r_desired,
            r_actual=tr.r_actual,
            status=tr.status,
            iterations=tr.iterations,
            step_time=tr.step_time,
            q_min=tr.q_min,
            q_max=tr.q_max,
            qd_min=tr.qd_min,
            qd_max=tr.qd_max,
        )
    return row


def _run_xval(config: RunConfig, case: Case, out: Path) -> dict:
    stream = SubproblemStream.load(out / "streams" / f"{case.scenario}.npz")
    preset = load_preset(config.preset)
    records = []
    previous = None
    for k in range(len(stream)):
        qp = stream.qp(k)
        t0 = time.perf_counter()
        sol = solve_qp(case.solver, qp, preset=config.preset, warm_start=previous)
        wall = time.perf_counter() - t0
        previous = sol if sol.solved else None
        cmp = compare_to_optimum(sol, qp, stream.x_ref[k], tol=preset.success_tol)
        solve_time = sol.solve_time if sol.solve_time is not None else wall
        records.append(
            (
                k,
                sol.status,
                cmp.passed,
                cmp.x_error,
                cmp.objective_gap,
                max(cmp.equality_residual, cmp.bound_violation),
                wall,
                solve_time,
                -1 if sol.iterations is None else sol.iterations,
            )
        )
    cols = (
        "k",
        "status",
        "passed",
        "x_error",
        "objective_gap",
        "violation",
        "wall_time",
        "solve_time",
        "iterations",
    )
    arr = {c: np.array([r[i] for r in records]) for i, c in enumerate(cols)}
    _save_npz_atomic(out / "steps" / f"xval__{case.scenario}__{case.solver}.npz", **arr)
    passed = arr["passed"].astype(bool)
    with_x = np.isfinite(arr["x_error"])
    charged = np.where(passed, arr["solve_time"], config.sgm_fail_time)
    return {
        "status": "ok",
        "problems": len(records),
        "success_rate": float(np.mean(passed)),
        "solved_rate": float(np.mean(arr["status"] == "solved")),
        "x_error_median": float(np.median(arr["x_error"][with_x])) if with_x.any() else np.inf,
        "x_error_worst": float(np.max(arr["x_error"][with_x])) if with_x.any() else np.inf,
        "objective_gap_worst": float(np.max(np.abs(arr["objective_gap"][with_x])))
        if with_x.any()
        else np.inf,
        "violation_worst": float(np.max(arr["violation"][with_x])) if with_x.any() else np.inf,
        "solve_time_median": float(np.median(arr["solve_time"])),
        "wall_time_median": float(np.median(arr["wall_time"])),
        "solve_time_sgm": shifted_geometric_mean(charged, config.sgm_shift),
        "success_tol": preset.success_tol,
    }


_RUNNERS = {"stream": _run_stream, "track": _run_track, "xval": _run_xval}


def run_case(config: RunConfig, case: Case) -> dict:
    """Run one case; never raises (an exception becomes status "error")."""
    out = Path(config.out)
    start = time.perf_counter()
    try:
        row = _RUNNERS[case.kind](config, case, out)
    except Exception as exc:
        row = {
            "status": "error",
            "message": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(limit=5),
        }
    row.update(asdict(case))
    row["key"] = case.key
    row["elapsed"] = time.perf_counter() - start
    _write_atomic(out / "cases" / f"{case.key}.json", json.dumps(row, default=_json_default))
    return row


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def finished_keys(out: Path) -> set[str]:
    """Keys of the cases already written under ``out``."""
    return {p.stem for p in (out / "cases").glob("*.json")}


def load_cases(out: Path) -> list[dict]:
    """Every finished case's row."""
    return [json.loads(p.read_text()) for p in sorted((out / "cases").glob("*.json"))]


def prepare(config: RunConfig) -> Path:
    """Create the output folders and write the run's configuration."""
    for solver in config.solvers:
        get_solver(solver)
    out = Path(config.out)
    for sub in ("cases", "steps", "streams", "results", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    return out


def execute(config: RunConfig, *, resume: bool = False, progress=None) -> list[dict]:
    """Run every case not yet finished (all of them unless ``resume``), in order.

    ``progress`` is called with (case, row) after each case. With ``config.jobs`` > 1 cases of
    one kind run in parallel processes (streams first, then tracking and cross-validation).
    """
    from rmpbench.environment import environment

    out = prepare(config)
    _write_atomic(out / "config.json", json.dumps(asdict(config), indent=2))
    env_path = out / "environment.json"
    if not (resume and env_path.exists()):
        _write_atomic(env_path, json.dumps(environment(), indent=2))
    done = finished_keys(out) if resume else set()
    todo = [c for c in config.cases() if c.key not in done]
    rows = []
    if config.jobs <= 1:
        for case in todo:
            row = run_case(config, case)
            rows.append(row)
            if progress:
                progress(case, row)
        return rows
    streams = [c for c in todo if c.kind == "stream"]
    rest = [c for c in todo if c.kind != "stream"]
    with ProcessPoolExecutor(max_workers=config.jobs) as pool:
        for batch in (streams, rest):
            futures = {pool.submit(run_case, config, c): c for c in batch}
            for fut in as_completed(futures):
                row = fut.result()
                rows.append(row)
                if progress:
                    progress(futures[fut], row)
    return rows

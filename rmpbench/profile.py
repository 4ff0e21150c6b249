"""What ``rmpbench run`` runs, as data: the run profile (solvers/run/default.toml, and
solvers/run/quick.toml's [run] over it for ``--quick``) turned into a :class:`RunConfig`.

The profile's [run] gives the case settings, repeats and the verdict's threshold; [paper]
the paper's comparison (the six methods at preset "paper", compiled tier); [front] the
time–accuracy front (the PLPE methods over tol, every other solver over the presets). Each
becomes one :class:`rmpbench.run.CaseSet`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from rmpbench.cases import CaseSettings
from rmpbench.data import data_dir, read_toml
from rmpbench.grid import Point
from rmpbench.registry import get_solver
from rmpbench.run import CaseSet, RunConfig
from rmpbench.words import Family

_RUN_KEYS: dict[str, type] = {
    "preset": str,
    "repeats": int,
    "backend_repeats": int,
    "track_families": list,
    "xval_stride": int,
    "case_time_limit": float,
    "loop_budget": float,
    "xval_budget": float,
    "min_steps": int,
    "python_api_steps": int,
    "sgm_shift": float,
    "sgm_fail_time": float,
    "verdict_success": float,
}
_TABLES = {
    "run": _RUN_KEYS,
    "paper": {"preset": str, "repeats": int},
    "front": {"scenarios": list, "plpe_tol": list, "presets": list},
}


def _checked(where: str, table: str, raw: Any) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: [{table}] must be a table")
    keys = _TABLES[table]
    unknown = set(raw) - set(keys)
    if unknown:
        raise ValueError(f"{where}: [{table}] has unknown keys {sorted(unknown)}")
    out = {}
    for key, value in raw.items():
        kind = keys[key]
        ok = isinstance(value, kind) or (kind is float and isinstance(value, int))
        if not ok or isinstance(value, bool):
            raise ValueError(f"{where}: [{table}] {key} must be a {kind.__name__}, got {value!r}")
        out[key] = kind(value)
    return out


@dataclass(frozen=True)
class Profile:
    """A run profile: the [run], [paper] and [front] tables, checked."""

    run: dict[str, Any]
    paper: dict[str, Any]
    front: dict[str, Any]


def load_profile(quick: bool = False) -> Profile:
    """solvers/run/default.toml, with quick.toml's [run] over its [run] when ``quick``."""
    tables: dict[str, dict[str, Any]] = {}
    for name in ("default", "quick") if quick else ("default",):
        path = data_dir("solvers") / "run" / f"{name}.toml"
        raw = read_toml(path)
        for table in _TABLES:
            if table in raw:
                tables.setdefault(table, {}).update(_checked(str(path), table, raw[table]))
    return Profile(tables.get("run", {}), tables.get("paper", {}), tables.get("front", {}))


def case_settings(run: dict[str, Any], **overrides: Any) -> CaseSettings:
    """The CaseSettings of a profile's [run] table, with ``overrides``."""
    names = {f.name for f in fields(CaseSettings)}
    values = {k: v for k, v in run.items() if k in names}
    values.update({k: v for k, v in overrides.items() if v is not None})
    return CaseSettings(**values)


def _family(solver: str) -> str:
    return str(get_solver(solver).family)


def run_config(
    scenarios: list[str],
    solvers: list[str],
    *,
    out: str,
    preset: str | None = None,
    quick: bool = False,
    repeats: int | None = None,
    paper: bool = True,
    front: bool = True,
    jobs: int = 1,
    scheduler: str | None = None,
    worker_timeout: float | None = None,
) -> RunConfig:
    """The RunConfig of ``rmpbench run``: the run's own case set, then the paper's
    comparison (unless ``paper`` is False or the run is at preset "paper"), then the
    time–accuracy front (unless ``front`` is False)."""
    prof = load_profile(quick)
    run = prof.run
    settings = case_settings(run, preset=preset, quick=quick)
    reps = repeats or run.get("repeats", 5)
    backend = repeats or run.get("backend_repeats", 1)
    families = run.get("track_families", [str(f) for f in Family if f != Family.CVXPY])
    loop = tuple(s for s in solvers if _family(s) in families)
    chosen = RunConfig(scenarios=scenarios, case_sets=[], settings=settings)  # names, files
    names = tuple(chosen.scenarios)
    sets = [CaseSet("run", names, loop, tuple(solvers), (Point(),), reps, backend)]
    methods = tuple(s for s in loop if _family(s) == Family.PLPE)
    paper_preset = prof.paper.get("preset", "paper")
    if paper and methods and settings.preset != paper_preset:
        point = Point.of(preset=paper_preset)
        sets.append(
            CaseSet("paper", names, methods, methods, (point,), prof.paper.get("repeats", reps),
                    both_tiers=False, timed_xval=False)
        )  # fmt: skip
    if front:
        sets += _front_sets(prof.front, names, loop)
    return RunConfig(
        scenarios=scenarios,
        case_sets=sets,
        settings=settings,
        out=out,
        verdict_success=run.get("verdict_success", 0.99),
        jobs=jobs,
        scheduler=scheduler,
        worker_timeout=worker_timeout,
        scenario_files=chosen.scenario_files,
    )


def _front_sets(front: dict[str, Any], scenarios: tuple[str, ...], loop: tuple[str, ...]):
    """The front's two case sets: the PLPE methods over tol, every other solver in closed
    loop over the presets; on the front's scenarios that the run has (else its first)."""
    where = tuple(s for s in front.get("scenarios", []) if s in scenarios) or scenarios[:1]
    methods = tuple(s for s in loop if _family(s) == Family.PLPE)
    others = tuple(s for s in loop if s not in methods)
    out = []
    tols = [Point.of(tol=t) for t in front.get("plpe_tol", [])]
    if methods and tols:
        out.append(CaseSet("front", where, methods, methods, tuple(tols), timed_xval=False))
    presets = [Point.of(preset=p) for p in front.get("presets", [])]
    if others and presets:
        out.append(CaseSet("front", where, others, others, tuple(presets), timed_xval=False))
    return out

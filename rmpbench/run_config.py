"""What ``rmpbench run`` runs, as data: the run profile (solvers/run/default.toml, and
solvers/run/quick.toml's [run] over it for ``--quick``) turned into a :class:`RunConfig`.

The profile's [run] gives the case settings, repeats and the verdict's threshold; [paper]
the paper's comparison (the six methods at preset "paper", compiled tier); [front] the
time–accuracy front (the PLPE methods over tol, every other solver over the presets). Each
becomes one :class:`rmpbench.run.CaseSet`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from rmpbench.cases import CaseSettings
from rmpbench.data import Key, check_table, check_tables, data_dir, read_toml
from rmpbench.errors import ConfigError
from rmpbench.grid import Point
from rmpbench.quick import read_quick
from rmpbench.registry import get_solver
from rmpbench.run import CaseSet, RunConfig
from rmpbench.words import Family


def _presets() -> list[str]:
    from rmpbench.presets import available_presets

    return available_presets()


def _scenarios() -> list[str]:
    from rmpbench.scenario import available_scenarios

    return available_scenarios()


_PRESET = Key(str, choices=_presets)
_COUNT = Key(int, 1)
_SECONDS = Key(float, 0.0, open_low=True, unit="s")
_RUN_KEYS: dict[str, Key] = {
    "preset": _PRESET,
    "repeats": _COUNT,
    "backend_repeats": _COUNT,
    "track_families": Key(list, item=str, choices=lambda: [str(f) for f in Family]),
    "xval_stride": _COUNT,
    "case_time_limit": _SECONDS,
    "loop_budget": _SECONDS,
    "xval_budget": _SECONDS,
    "min_steps": _COUNT,
    "python_api_steps": Key(int, 0),
    "sgm_shift": Key(float, 0.0, unit="s"),
    "sgm_fail_time": _SECONDS,
    "verdict_success": Key(float, 0.0, 1.0, open_low=True),
}
_TABLES: dict[str, dict[str, Key]] = {
    "run": _RUN_KEYS,
    "paper": {"preset": _PRESET, "repeats": _COUNT},
    "front": {
        "scenarios": Key(list, item=str, choices=_scenarios),
        "plpe_tol": Key(list, 0.0, open_low=True, item=float),
        "presets": Key(list, item=str, choices=_presets),
    },
}
#: The tables each profile file may hold (quick.toml's [quick] is rmpbench.quick's).
_FILES = {"default": tuple(_TABLES), "quick": ("quick", *_TABLES)}


@dataclass(frozen=True)
class Profile:
    """A run profile: the [run], [paper] and [front] tables, checked."""

    run: dict[str, Any]
    paper: dict[str, Any]
    front: dict[str, Any]


def load_profile(quick: bool = False, folder: Path | None = None) -> Profile:
    """solvers/run/default.toml (in ``folder``, default the packaged solvers/run), with
    quick.toml's [run] over its [run] when ``quick``; every value checked, and every preset
    it names loaded.

    Raises:
        ConfigError: a table or key unknown, or a value out of range or of the wrong kind,
            or a preset named that cannot be loaded; naming the file, key and value.
    """
    folder = folder or data_dir("solvers") / "run"
    tables: dict[str, dict[str, Any]] = {}
    for name in ("default", "quick") if quick else ("default",):
        path = folder / f"{name}.toml"
        raw = read_toml(path)
        check_tables(str(path), raw, _FILES[name])
        if name == "quick":
            read_quick(path)  # its [quick] table, checked here too
        for table, keys in _TABLES.items():
            if table in raw:
                checked = check_table(str(path), table, raw[table], keys)
                _check_presets(path, table, checked)
                tables.setdefault(table, {}).update(checked)
    return Profile(tables.get("run", {}), tables.get("paper", {}), tables.get("front", {}))


def _check_presets(path: Path, table: str, values: dict[str, Any]) -> None:
    """Load every preset a table names, so a broken preset file is reported here, as named
    by this file's key."""
    from rmpbench.presets import load_preset

    named = [("preset", values["preset"])] if "preset" in values else []
    named += [("presets", p) for p in values.get("presets", [])]
    for key, name in named:
        try:
            load_preset(name)
        except ValueError as exc:
            raise ConfigError(f"{path}: [{table}] {key} names preset {name!r}: {exc}") from None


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
            CaseSet(
                "paper",
                names,
                methods,
                methods,
                (point,),
                prof.paper.get("repeats", reps),
                both_tiers=False,
                timed_xval=False,
            )
        )
    if front:
        sets += _front_sets(prof.front, names, loop)
    check_backend_settings(sets, settings.preset)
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


def check_backend_settings(sets: list[CaseSet], preset: str) -> None:
    """Check the settings each preset of the run gives each of its solvers (its
    ``[backends.NAME]`` or ``[plpe]`` table) against what the solver takes, before any case.

    Raises:
        ConfigError: naming the preset's file, the solver and the setting.
    """
    from rmpbench.presets import load_preset
    from rmpbench.settings import check_settings

    for case_set in sets:
        for point in case_set.points:
            spec = load_preset(point.preset(preset))
            for name in dict.fromkeys(case_set.loop_solvers + case_set.xval_solvers):
                solver = get_solver(name)
                takes = getattr(solver, "spec", None)
                if takes is None:
                    continue
                try:
                    check_settings(name, takes, spec.settings_for(name, solver.family))
                except ValueError as exc:
                    table = "plpe" if solver.family == Family.PLPE else f"backends.{name}"
                    raise ConfigError(f"preset {spec.name!r}, [{table}]: {exc}") from None


def solver_front_points(solver: str, front: dict[str, Any]) -> tuple[Point, ...]:
    """The points of ``solver`` on the front of a profile's [front] table: each ``plpe_tol``
    for a PLPE method (at the run's preset), each of ``presets`` for every other solver."""
    if _family(solver) == Family.PLPE:
        return tuple(Point.of(tol=t) for t in front.get("plpe_tol", []))
    return tuple(Point.of(preset=p) for p in front.get("presets", []))


def _front_sets(front: dict[str, Any], scenarios: tuple[str, ...], loop: tuple[str, ...]):
    """The front's two case sets: the PLPE methods over tol, every other solver in closed
    loop over the presets; on the front's scenarios that the run has (else its first)."""
    where = tuple(s for s in front.get("scenarios", []) if s in scenarios) or scenarios[:1]
    methods = tuple(s for s in loop if _family(s) == Family.PLPE)
    others = tuple(s for s in loop if s not in methods)
    out = []
    for group in (methods, others):
        points = solver_front_points(group[0], front) if group else ()
        if points:
            out.append(CaseSet("front", where, group, group, points, timed_xval=False))
    return out

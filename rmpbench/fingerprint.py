"""The inputs of a run's settings fingerprint: every value that determines its results.

One builder for a run and a sweep: each scenario file's SHA-256 with T, τ, λ, κ, ν as run
(at each scenario point of the run's grids), the case settings, every case set (solvers,
points, repeats, tiers, what is timed; two sets of one name, like the front's two, each
under its own head), the values of every preset a case uses, the package and rmpbench
versions, the format of the case keys, and what each solver from outside rmpbench runs: a
C library's SHA-256 (its bytes, whatever its path) and a plug-in's distribution version
(a plug-in module, or a solver registered from a script, that no distribution installed:
the SHA-256 of its file). :func:`rmpbench.store.fingerprint` of these is the run's
settings fingerprint; the store refuses to mix fingerprints.
"""

from __future__ import annotations

import hashlib
import platform
import sys
from dataclasses import asdict
from importlib import metadata, util
from pathlib import Path
from typing import Any

from rmpbench.naming import KEY_FORMAT
from rmpbench.scenario import ScenarioSource


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k in sorted(value):
            _flatten(f"{prefix}.{k}" if prefix else str(k), value[k], out)
    else:
        out[prefix] = value


def _scenarios(config, sources: dict[str, ScenarioSource]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for s in config.case_sets:
        for name in s.scenarios:
            for point in {p.scenario_part() for p in s.points}:
                head = f"scenario {name}" + (f" at {point.label}" if point else "")
                if f"{head}: file sha256" in out:
                    continue
                sc = config.settings.scenario(sources[name], point)
                out[f"{head}: file sha256"] = sources[name].sha256
                for key, value in (("T", sc.T), ("tau", sc.tau), ("lambda", sc.lam)):
                    out[f"{head}: {key}"] = value
                out[f"{head}: kappa"] = sc.kappa
                out[f"{head}: nu"] = sc.nu
                for key, value in sc.task.settings().items():  # the QP class (rmpbench.task)
                    out[f"{head}: task {key}"] = value
    return out


def _presets(config) -> dict[str, Any]:
    from rmpbench.presets import load_preset

    names = {config.preset} | {p.preset(config.preset) for s in config.case_sets for p in s.points}
    out: dict[str, Any] = {}
    for name in sorted(names):
        values = asdict(load_preset(name))
        flat: dict[str, Any] = {}
        _flatten("", {k: v for k, v in values.items() if k not in ("name", "description")}, flat)
        out.update({f"preset {name} {k}": v for k, v in flat.items()})
    return out


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex), or "missing: PATH" when it cannot be read here."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError as exc:
        return f"missing: {path} ({type(exc).__name__})"


def _module_sha256(module: str) -> str:
    """The SHA-256 of the file of Python module ``module``."""
    loaded = sys.modules.get(module)
    origin = getattr(loaded, "__file__", None)
    if origin is None:
        try:
            spec = util.find_spec(module)
        except (ImportError, ValueError):
            spec = None
        origin = getattr(spec, "origin", None)
    if origin is None or not Path(origin).is_file():
        return f"no file for module {module}"
    return f"module {module} sha256 {file_sha256(origin)}"


def _code_of(name: str, solver: Any, plugins: dict[str, str]) -> str:
    """What a plug-in or script solver runs: "DIST VERSION", else its module file's hash."""
    package = plugins.get(name)
    if package is not None:
        try:
            return f"{package} {metadata.version(package)}"
        except metadata.PackageNotFoundError:
            return _module_sha256(package)  # an entry point of no distribution: its module
    return _module_sha256(type(solver).__module__)


def _solvers(config) -> dict[str, Any]:
    """Per solver from outside rmpbench: its C library's SHA-256 and prefix, and the version
    or file hash of the plug-in or script that registered it."""
    from rmpbench.registry import ADDED, PLUGINS, get_solver

    names = {n for c in config.case_sets for n in (*c.loop_solvers, *c.xval_solvers)}
    out: dict[str, Any] = {}
    for name in sorted(names):
        solver = get_solver(name)
        library = getattr(solver, "library_path", None)
        if library is not None:
            out[f"solver {name}: library sha256"] = file_sha256(library)
            out[f"solver {name}: library prefix"] = getattr(solver, "prefix", None)
        if name in PLUGINS or (name in ADDED and library is None):
            out[f"solver {name}: code"] = _code_of(name, solver, PLUGINS)
    return out


def _set_heads(config) -> list[str]:
    """The head of each case set's entries: set NAME, and set NAME #1, #2, … in order for
    a name two sets share (the front's PLPE tolerances and its other solvers' presets)."""
    names = [c.name for c in config.case_sets]
    seen: dict[str, int] = {}
    heads = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        heads.append(f"set {name}" + (f" #{seen[name]}" if names.count(name) > 1 else ""))
    return heads


def fingerprint_inputs(config, sources: dict[str, ScenarioSource]) -> dict[str, Any]:
    """Every value that determines the results of ``config`` (a RunConfig), flat."""
    from rmpbench.environment import package_versions

    s: dict[str, Any] = {"kind": config.kind, "preset": config.preset}
    s.update(_scenarios(config, sources))
    s.update(_presets(config))
    s.update({f"run {k}": v for k, v in asdict(config.settings).items() if k != "preset"})
    s["run verdict_success"] = config.verdict_success
    if config.grid is not None:
        s["grid"] = {k: list(v) for k, v in config.grid.items()}
    for head, c in zip(_set_heads(config), config.case_sets, strict=True):
        s[f"{head}: scenarios"] = list(c.scenarios)
        s[f"{head}: solvers in closed loop"] = list(c.loop_solvers)
        s[f"{head}: solvers on the stream"] = list(c.xval_solvers)
        s[f"{head}: points"] = [p.label for p in c.points]
        for key in ("repeats", "backend_repeats", "both_tiers", "timed_loops", "timed_xval"):
            s[f"{head}: {key}"] = getattr(c, key)
    s.update(_solvers(config))
    s["case key format"] = KEY_FORMAT
    s.update({f"version {k}": v for k, v in package_versions().items()})
    s["version python"] = platform.python_version()
    return s

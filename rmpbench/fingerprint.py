"""The inputs of a run's settings fingerprint: every value that determines its results.

One builder for a run and a sweep: each scenario file's SHA-256 with T, τ, λ, κ, ν as run
(at each scenario point of the run's grids), the case settings, every case set (solvers,
points, repeats, tiers, what is timed), the values of every preset a case uses, and the
package and rmpbench versions. :func:`rmpbench.store.fingerprint` of these is the run's
settings fingerprint; the store refuses to mix fingerprints.
"""

from __future__ import annotations

import platform
from dataclasses import asdict
from typing import Any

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
    for c in config.case_sets:
        head = f"set {c.name}"
        s[f"{head}: scenarios"] = list(c.scenarios)
        s[f"{head}: solvers in closed loop"] = list(c.loop_solvers)
        s[f"{head}: solvers on the stream"] = list(c.xval_solvers)
        s[f"{head}: points"] = [p.label for p in c.points]
        for key in ("repeats", "backend_repeats", "both_tiers", "timed_loops", "timed_xval"):
            s[f"{head}: {key}"] = getattr(c, key)
    s.update({f"version {k}": v for k, v in package_versions().items()})
    s["version python"] = platform.python_version()
    return s

"""Accuracy presets: solver settings as data, read from solvers/<preset>.toml."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from rmpbench.data import data_dir

_PLPE_KEYS = {"tol": float, "max_iter": int, "omega": float, "rcond": float}


@dataclass(frozen=True)
class Preset:
    """One accuracy preset.

    Attributes:
        name: the preset's name (its file name without .toml).
        description: one line for `rmpbench list presets`.
        success_tol: ‖x − x*‖∞ [rad/s] under which an answer passes cross-validation.
        feasibility_tol: worst violation of Jx = rdot or the bounds tolerated in an answer
            labelled "solved" (else it is relabelled "failed").
        kkt_tol: the largest scaled KKT residual (rmpbench.checks.kkt_residuals) of an
            answer labelled "solved" (else it is relabelled "inaccurate").
        plpe: tol, max_iter, omega, rcond for the six PLPE methods.
        backends: per-solver keyword settings, keyed by registry name.
    """

    name: str
    description: str
    success_tol: float
    feasibility_tol: float
    kkt_tol: float
    plpe: dict[str, Any]
    backends: dict[str, dict[str, Any]]

    def settings_for(self, solver: str, family: str | None = None) -> dict[str, Any]:
        """The settings a solver gets under this preset (PLPE methods, the six and any other
        of ``family`` "plpe", share one table)."""
        from rmpbench.plpe.methods import METHODS

        if solver in METHODS or family == "plpe":
            return dict(self.plpe)
        return dict(self.backends.get(solver, {}))


def available_presets() -> list[str]:
    """Names of the presets found in solvers/."""
    return sorted(p.stem for p in data_dir("solvers").glob("*.toml"))


def load_preset(name: str) -> Preset:
    """Read and validate solvers/<name>.toml (or a path to such a file).

    Raises:
        ValueError: not a string, an unknown preset, or a malformed file.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(
            f"preset: expected a preset name ({', '.join(available_presets())}) or a .toml "
            f"path, got {name!r}"
        )
    return _load_preset(name)


@cache
def _load_preset(name: str) -> Preset:
    path = Path(name)
    if path.suffix != ".toml":
        path = data_dir("solvers") / f"{name}.toml"
        if not path.is_file():
            raise ValueError(
                f"preset: unknown preset {name!r}; valid presets: {', '.join(available_presets())}"
            )
    with path.open("rb") as fh:
        raw = tomllib.load(fh)
    where = str(path)
    head = raw.get("preset")
    if not isinstance(head, dict):
        raise ValueError(f"{where}: missing table [preset]")
    if "success_tol" not in head:
        raise ValueError(f"{where}: [preset] is missing key 'success_tol'")
    plpe = raw.get("plpe")
    if not isinstance(plpe, dict):
        raise ValueError(f"{where}: missing table [plpe]")
    parsed: dict[str, Any] = {}
    for key, kind in _PLPE_KEYS.items():
        if key not in plpe:
            raise ValueError(f"{where}: [plpe] is missing key {key!r}")
        value = plpe[key]
        if not isinstance(value, int | float) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"{where}: [plpe] {key} must be a positive number, got {value!r}")
        parsed[key] = kind(value)
    unknown = set(plpe) - set(_PLPE_KEYS)
    if unknown:
        raise ValueError(f"{where}: [plpe] has unknown keys {sorted(unknown)}")
    backends = raw.get("backends", {})
    if not isinstance(backends, dict):
        raise ValueError(f"{where}: [backends] must be a table of tables")
    return Preset(
        name=path.stem,
        description=str(head.get("description", "")),
        success_tol=float(head["success_tol"]),
        feasibility_tol=float(head.get("feasibility_tol", 10 * float(head["success_tol"]))),
        kkt_tol=float(head.get("kkt_tol", float(head["success_tol"]))),
        plpe=parsed,
        backends={k: dict(v) for k, v in backends.items()},
    )

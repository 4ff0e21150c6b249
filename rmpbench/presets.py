"""Accuracy presets: solver settings as data, read from solvers/<preset>.toml."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from rmpbench.data import Key, check_table, check_tables, data_dir, read_toml
from rmpbench.errors import ConfigError
from rmpbench.words import PLPE_METHODS, Family

_POSITIVE = Key(float, 0.0, open_low=True)
#: [preset]: the tolerances [rad/s, or relative for kkt_tol] and one line of text.
_PRESET_KEYS = {
    "description": Key(str),
    "success_tol": _POSITIVE,
    "feasibility_tol": _POSITIVE,
    "kkt_tol": _POSITIVE,
}
#: [plpe]: Algorithm 1's stop at ‖e(U)‖₂ ≤ tol, its iteration cap, ω of eq. (18), rcond.
_PLPE_KEYS = {"tol": _POSITIVE, "max_iter": Key(int, 1), "omega": _POSITIVE, "rcond": _POSITIVE}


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
        of family :attr:`~rmpbench.words.Family.PLPE`, share one table)."""
        if solver in PLPE_METHODS or family == Family.PLPE:
            return dict(self.plpe)
        return dict(self.backends.get(solver, {}))


def available_presets() -> list[str]:
    """Names of the presets found in solvers/."""
    return sorted(p.stem for p in data_dir("solvers").glob("*.toml"))


def load_preset(name: str) -> Preset:
    """Read and validate solvers/<name>.toml (or a path to such a file).

    Raises:
        ConfigError: (a ValueError) not a string, an unknown preset, or a malformed file:
            a table missing, a key unknown, or a value of the wrong kind or out of range.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(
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
            raise ConfigError(
                f"preset: unknown preset {name!r}; valid presets: {', '.join(available_presets())}"
            )
    where = str(path)
    if not path.is_file():
        raise ConfigError(f"preset: {where} is not a file (a preset name or a .toml path)")
    raw = read_toml(path)
    check_tables(where, raw, ("preset", "plpe", "backends"))
    for table in ("preset", "plpe"):
        if table not in raw:
            raise ConfigError(f"{where}: missing table [{table}] (see solvers/paper.toml)")
    head = check_table(where, "preset", raw["preset"], _PRESET_KEYS, required=["success_tol"])
    parsed = check_table(where, "plpe", raw["plpe"], _PLPE_KEYS, required=_PLPE_KEYS)
    backends = raw.get("backends", {})
    bad = (
        None
        if not isinstance(backends, dict)
        else next((k for k, v in backends.items() if not isinstance(v, dict)), None)
    )
    if not isinstance(backends, dict) or bad is not None:
        raise ConfigError(
            f"{where}: [backends] must be a table of tables [backends.SOLVER]"
            + (f"; backends.{bad} = {backends[bad]!r} is not a table" if bad else "")
        )
    return Preset(
        name=path.stem,
        description=str(head.get("description", "")),
        success_tol=head["success_tol"],
        feasibility_tol=head.get("feasibility_tol", 10 * head["success_tol"]),
        kkt_tol=head.get("kkt_tol", head["success_tol"]),
        plpe=parsed,
        backends={k: dict(v) for k, v in backends.items()},
    )

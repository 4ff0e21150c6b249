"""Command-line names checked before any work starts: scenarios, solvers, presets."""

from __future__ import annotations

from rmpbench.errors import RmpbenchError

EXIT_USAGE = 2


class UsageError(RmpbenchError):
    """A bad name or value on the command line (exit status 2)."""


def _split(value: str, what: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if not names:
        raise UsageError(f"{what}: no {what} given ({value!r}); name at least one, or 'all'")
    return names


def resolve_scenarios(value: str) -> list[str]:
    """'all', a comma list of names, or .toml paths (absolute or relative)."""
    from rmpbench.scenario import available_scenarios, load_scenario

    valid = available_scenarios()
    if value == "all":
        return valid
    names = _split(value, "scenarios")
    for name in names:
        try:
            load_scenario(name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    return names


def resolve_solvers(value: str) -> list[str]:
    """'all', 'plpe', 'qp', or a comma list of registry names."""
    from rmpbench.registry import available_solvers

    if value in ("all", "plpe", "qp"):
        return available_solvers(None if value == "all" else value)
    names = _split(value, "solvers")
    valid = available_solvers()
    bad = [n for n in names if n not in valid]
    if bad:
        raise UsageError(
            f"solver: unknown solver(s) {', '.join(bad)}; valid solvers: "
            f"{', '.join(valid)} (or all, plpe, qp)"
        )
    return names


def resolve_preset(value: str) -> str:
    """A preset name from `rmpbench list presets`."""
    from rmpbench.presets import available_presets

    if value not in available_presets():
        raise UsageError(
            f"preset: unknown preset {value!r}; valid presets: {', '.join(available_presets())}"
        )
    return value

"""Command-line names checked before any work starts: scenarios, solvers, presets."""

from __future__ import annotations

from rmpbench.errors import ConfigError, RmpbenchError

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
        except ValueError as exc:  # a TOML decode error, a check of numpy or yourdfpy
            raise UsageError(str(exc)) from None
    return names


#: How a C-ABI library is named on the command line: c:PATH[:PREFIX][?NAME=VALUE&…] (the
#: registry's rmpbench.registry.C_LIBRARY, kept here so that the parser imports no solver).
C_LIBRARY = "c:"


def c_library(item: str) -> tuple[str, str | None]:
    """(path, prefix or None) of a ``c:PATH[:PREFIX]`` item (the prefix: a C identifier
    after the last colon; settings after a ``?``: :func:`rmpbench.c_abi.split_settings`)."""
    from rmpbench.c_abi import split_settings
    from rmpbench.c_abi.library import check_prefix

    body = split_settings(item.removeprefix(C_LIBRARY))[0]
    path, colon, tail = body.rpartition(":")
    if colon and path:
        try:
            return path, check_prefix(tail)
        except ConfigError:
            pass
    return body, None


def check_c_item(item: str, rest: list[str]) -> None:
    """Refuse a ``c:PATH[:PREFIX]`` item that names no library file: a bare ``c:``, a
    directory, or a path cut at a comma (``rest``: the items after it on the command line).

    Raises:
        UsageError: saying what is wrong and how to name the library.
    """
    from pathlib import Path

    path, _ = c_library(item)
    if not path.strip():
        raise UsageError(
            f"solver: {item!r} names no library; write c:PATH[:PREFIX], e.g. "
            "c:./libmysolver.so or c:/opt/lib/libmysolver.so:mysolver"
        )
    library = Path(path).expanduser()
    if library.is_dir():
        raise UsageError(
            f"solver: {item}: {library} is a directory; name the shared library file in it, "
            "e.g. c:DIR/libNAME.so"
        )
    if library.exists():
        return
    for end in range(1, len(rest) + 1):
        joined = ",".join([item, *rest[:end]])
        if Path(c_library(joined)[0]).expanduser().exists():
            raise UsageError(
                f"solver: {joined}: a library path cannot hold a comma: --solvers separates "
                f"its items with commas, so it read {item} and {', '.join(rest[:end])}; link "
                "or copy the library to a path without one"
            )


def register_c_library(item: str, rest: list[str] | None = None) -> tuple[str | None, str]:
    """Register the library of a ``c:PATH[:PREFIX]`` item (PATH made absolute, so that
    workers started elsewhere find it): (its registry name, ""), or (None, why it is
    refused; rmpbench.registry.UNAVAILABLE has it too). A library already registered under
    its name is taken as it is.

    Raises:
        UsageError: no library file named (:func:`check_c_item`; ``rest``: the items after
            it), or its name is taken by another solver.
    """
    from pathlib import Path

    from rmpbench.c_abi import split_settings
    from rmpbench.compiled.solver import Unavailable
    from rmpbench.registry import register_c_solver

    try:
        settings = split_settings(item)[1]
    except ConfigError as exc:
        raise UsageError(f"solver: {exc}") from None
    check_c_item(item, rest or [])
    path, prefix = c_library(item)
    library = Path(path).expanduser().resolve()
    try:
        solver = register_c_solver(None, library, prefix, settings=settings)
    except Unavailable as exc:
        return None, str(exc)
    except RmpbenchError as exc:
        same = _registered_c_library(library, prefix, settings)
        if same is None:
            raise UsageError(f"solver: {item}: {exc}") from None
        return same, ""
    return solver.name, ""


def _registered_c_library(path, prefix: str | None, settings: dict) -> str | None:
    """The name of a registered C-ABI solver of ``path`` (and ``prefix``, and the values
    ``settings`` give), if any."""
    from rmpbench.registry import available_solvers, get_solver

    for name in available_solvers():
        entry = get_solver(name)
        if getattr(entry, "library_path", None) == path and prefix in (None, entry.prefix):
            if all(entry.defaults.get(k) == v for k, v in settings.items()):
                return name
    return None


def resolve_solvers(value: str) -> list[str]:
    """'all', 'plpe', 'qp', or a comma list of registry names and C-ABI libraries
    ``c:PATH[:PREFIX]`` (registered here; a library refused is a usage error with its
    reason)."""
    from rmpbench.registry import available_solvers

    if value in ("all", "plpe", "qp"):
        return available_solvers(None if value == "all" else value)
    names = []
    items = _split(value, "solvers")
    for i, item in enumerate(items):
        if not item.startswith(C_LIBRARY):
            names.append(item)
            continue
        name, reason = register_c_library(item, items[i + 1 :])
        if name is None:
            raise UsageError(f"solver: {item} is not usable: {reason}")
        names.append(name)
    from rmpbench.registry import UNAVAILABLE

    valid = available_solvers()
    bad = [n for n in names if n not in valid]
    known = [f"{n} ({UNAVAILABLE[n]})" for n in bad if n in UNAVAILABLE]
    if known:
        raise UsageError(f"solver: not available here: {'; '.join(known)}")
    if bad:
        raise UsageError(
            f"solver: unknown solver(s) {', '.join(bad)}; valid solvers: "
            f"{', '.join(valid)} (or all, plpe, qp, or c:PATH[:PREFIX] for a C-ABI library)"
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

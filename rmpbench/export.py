"""The verified subproblem streams exported as a qpbenchmark test set.

:func:`export_streams` writes, into one folder::

    problems/<scenario>_<step:06d>.npz   one QP per file (qpsolvers.Problem.save)
    rmp_streams.py                       a qpbenchmark.TestSet over those files
    optima.parquet                       the verified optimum of every problem, in sequence
    README.md                            what the files are and how to run qpbenchmark on them

The module and the README are rendered from the jinja2 templates
``rmpbench/templates/rmp_streams.py.j2`` and ``export_readme.md.j2``.

Every problem is ``min ½xᵀHx + cᵀx  s.t.  Jx = rdot,  lb ≤ x ≤ ub`` in qpsolvers' form
(P = H, q = c, A = J, b = rdot, no G, h). qpbenchmark itself is not needed to export; it is
needed to run the test set (``pip install rmpbench[export]``).
"""

from __future__ import annotations

import inspect
import json
import re
import textwrap
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jinja2
import pyarrow as pa
import pyarrow.parquet as pq
import qpsolvers

from rmpbench.errors import ConfigError
from rmpbench.presets import available_presets, load_preset
from rmpbench.reference import reference_qp
from rmpbench.scenario import Scenario, load_scenario
from rmpbench.stream import SubproblemStream, subproblems

#: Name of the generated test-set module; qpbenchmark's command line derives the class
#: name from the file name ("rmp_streams" -> "RmpStreams").
TEST_SET_MODULE = "rmp_streams"
TEST_SET_CLASS = "RmpStreams"

#: Time limit [s] of every qpbenchmark settings: these QPs are 6×6 with 3 equalities and
#: are solved in micro- to milliseconds, so qpbenchmark's 10 s default only slows failures.
RUNTIME_LIMIT = 1.0

#: The relative KKT tolerance to which the reference optima are verified.
REFERENCE_TOL: float = inspect.signature(reference_qp).parameters["tol"].default

#: Column order of optima.parquet.
OPTIMA_COLUMNS = (
    "name",
    "optimal_cost",
    "x_opt",
    "dual_opt",
    "active",
    "scenario",
    "step",
    "previous",
    "n",
    "m",
)

_STEM = re.compile(r"^(?P<scenario>[A-Za-z0-9_]+)_(?P<step>\d{6,})\.npz$")


def safe_name(name: str) -> str:
    """``name`` with every character outside [A-Za-z0-9_] replaced by "_"."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not out:
        raise ConfigError(f"scenario: name {name!r} has no usable character")
    return out


def problem_name(scenario: str, step: int) -> str:
    """The name (and file stem) of the QP of control step ``step`` of ``scenario``."""
    return f"{safe_name(scenario)}_{int(step):06d}"


def _load(name: str, quick: bool) -> Scenario:
    scenario = load_scenario(name)
    if quick:
        from rmpbench.quick import quick_scenario

        scenario = quick_scenario(scenario)
    return scenario


def _loaded(scenarios: list[str], quick: bool) -> tuple[list[Scenario], list[str]]:
    """The scenarios and their sanitised names; ValueError when two names collide."""
    loaded = [_load(str(s), quick) for s in scenarios]
    names = [safe_name(sc.name) for sc in loaded]
    seen: dict[str, str] = {}
    for given, safe in zip(scenarios, names, strict=True):
        if safe in seen:
            raise ConfigError(
                f"scenarios: {seen[safe]!r} and {given!r} are both exported as {safe!r}"
            )
        seen[safe] = str(given)
    return loaded, names


def export_streams(
    scenarios: list[str], out: Path, *, stride: int = 1, quick: bool = False
) -> Path:
    """Write the verified streams of ``scenarios`` as a qpbenchmark test set into ``out``.

    Args:
        scenarios: packaged scenario names or paths to .toml files (a path's stem names it).
        out: the output folder (created; a previous export's problem files in it are
            replaced); never a run's or sweep's folder (refused: its results/ would mix with
            qpbenchmark's).
        stride: keep every ``stride``-th control step of each stream.
        quick: use the control step of ``rmpbench run --quick`` (solvers/run/quick.toml).

    Returns:
        The path of the generated test-set file, ``out/rmp_streams.py``.

    Raises:
        ValueError: no scenario, an unknown scenario, stride < 1, two scenarios whose
            sanitised names collide, or ``out`` a run's or sweep's folder (a ConfigError).
        rmpbench.reference.ReferenceFailure: a step whose optimum cannot be verified.
    """
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ConfigError(f"stride: must be an integer ≥ 1, got {stride!r}")
    if not scenarios:
        raise ConfigError("scenarios: at least one scenario is needed")
    out = Path(out)
    _refuse_run_folder(out)
    loaded, names = _loaded(scenarios, quick)
    problems_dir = out / "problems"
    problems_dir.mkdir(parents=True, exist_ok=True)
    _clear_previous(out)
    (out / "results").mkdir(exist_ok=True)

    rows: list[dict[str, Any]] = []
    taus: dict[str, float] = {}
    for scenario, safe in zip(loaded, names, strict=True):
        stream = subproblems(scenario, stride=stride)
        taus[safe] = scenario.tau
        rows.extend(_write_stream(stream, safe, problems_dir))

    meta = {
        "scenarios": names,
        "stride": stride,
        "quick": quick,
        "tau": taus,
        "dual_convention": "qpsolvers: P x + q + A^T y + z_box = 0 (y = -ς of the paper)",
        "reference_tol": REFERENCE_TOL,
    }
    optima = _write_optima(rows, out, meta)
    test_set = out / f"{TEST_SET_MODULE}.py"
    test_set.write_text(_test_set_source(names, stride, quick, taus), encoding="utf-8")
    (out / "README.md").write_text(
        _readme(names, stride, quick, taus, len(rows), optima.name), encoding="utf-8"
    )
    return test_set


def _refuse_run_folder(out: Path) -> None:
    """Refuse ``out`` when it is a run's or a sweep's folder: the test set and qpbenchmark's
    results/ would mix with the run's own results/ and report."""
    marks = [name for name in ("cases", "settings.json") if (out / name).exists()]
    if marks:
        raise ConfigError(
            f"out: {out} is the folder of a run or sweep (it holds {' and '.join(marks)}); "
            "export writes a qpbenchmark test set (problems/, rmp_streams.py, optima.parquet, "
            "README.md, and qpbenchmark's results/) that would mix with that run's results; "
            f"give the test set a folder of its own, e.g. --out {out / 'qpbenchmark'}"
        )


def _clear_previous(out: Path) -> None:
    """Remove the files a previous export wrote into ``out`` (never anything else)."""
    for path in (out / "problems").glob("*.npz"):
        if _STEM.match(path.name):
            path.unlink()
    (out / "optima.parquet").unlink(missing_ok=True)
    earlier = sorted((out / "results").glob(f"{TEST_SET_MODULE}.*"))
    if earlier:
        warnings.warn(
            f"{out / 'results'} holds the results of an earlier qpbenchmark run of this test "
            f"set ({', '.join(p.name for p in earlier)}); qpbenchmark reuses the results of "
            "problems with the same names, so delete them before running it again",
            stacklevel=3,
        )


def _write_stream(stream: SubproblemStream, safe: str, problems_dir: Path) -> list[dict]:
    """Save every QP of ``stream`` and return its rows of optima."""
    rows = []
    previous: str | None = None
    n, m = stream.qps.c.shape[1], stream.qps.rdot.shape[1]
    for k in range(len(stream)):
        name = problem_name(safe, int(stream.step[k]))
        qp = stream.qp(k)
        A, b = (qp.J, qp.rdot) if m else (None, None)  # the cost form: no equality rows
        problem = qpsolvers.Problem(P=qp.H, q=qp.c, G=None, h=None, A=A, b=b, lb=qp.lb, ub=qp.ub)
        problem.save(str(problems_dir / f"{name}.npz"))
        x = stream.x_ref[k]
        rows.append(
            {
                "name": name,
                "optimal_cost": qp.objective(x),
                "x_opt": [float(v) for v in x],
                # qpsolvers' sign: P x + q + Aᵀy + z_box = 0, i.e. y = −ς (paper eq. (15))
                "dual_opt": [float(-v) for v in stream.dual_ref[k]],
                "active": [bool(v) for v in stream.active[k]],
                "scenario": safe,
                "step": int(stream.step[k]),
                "previous": previous,
                "n": int(n),
                "m": int(m),
            }
        )
        previous = name
    return rows


def _write_optima(rows: Sequence[dict[str, Any]], out: Path, meta: dict[str, Any]) -> Path:
    """optima.parquet: the typed columns of :data:`OPTIMA_COLUMNS` (lists as Arrow lists),
    with ``meta`` as JSON in the schema's metadata under "rmpbench"."""
    schema = pa.schema(
        [
            ("name", pa.string()),
            ("optimal_cost", pa.float64()),
            ("x_opt", pa.list_(pa.float64())),
            ("dual_opt", pa.list_(pa.float64())),
            ("active", pa.list_(pa.bool_())),
            ("scenario", pa.string()),
            ("step", pa.int64()),
            ("previous", pa.string()),
            ("n", pa.int64()),
            ("m", pa.int64()),
        ],
        metadata={"rmpbench": json.dumps(meta)},
    )
    table = pa.Table.from_pylist(list(rows), schema=schema)
    path = out / "optima.parquet"
    pq.write_table(table, path)
    return path


def _accuracy_note() -> str:
    """What accuracy the optima have and what rmpbench's presets ask of an answer."""
    presets = ", ".join(f"{p} {load_preset(p).success_tol:g}" for p in available_presets())
    return (
        f"Every optimum was verified by rmpbench's KKT check to {REFERENCE_TOL:g} relative to "
        "the data, so all four qpbenchmark settings, high_accuracy (1e-9) included, can be "
        "met; rmpbench's presets count an answer correct when ||x - x*||_inf <= success_tol "
        f"[rad/s] ({presets})."
    )


def _kept(stride: int) -> str:
    """ "every control step", or "one control step in K"."""
    return "every control step" if stride == 1 else f"one control step in {stride}"


def _wrapped(text: str, width: int = 88) -> str:
    """``text`` as a parenthesised concatenation of string literals, for generated code."""
    lines = textwrap.wrap(text, width, break_on_hyphens=False, break_long_words=False)
    pieces = [json.dumps(line + " ") for line in lines[:-1]] + [json.dumps(lines[-1])]
    return "(\n" + "".join(f"    {piece}\n" for piece in pieces) + ")"


def _describe(names: Sequence[str], stride: int, quick: bool, taus: dict[str, float]) -> str:
    steps = ", ".join(f"{s} (tau = {taus[s]:g} s)" for s in names)
    return (
        "Redundancy-resolution QPs of repetitive motion planning (Zhang et al.) exported by "
        "rmpbench: min 1/2 x^T H x + c^T x s.t. J x = rdot, lb <= x <= ub, one problem per "
        "control step along each scenario's reference trajectory (the closed loop driven by "
        f"the verified optima). Scenarios: {steps}; {_kept(stride)} kept"
        f"{' (rmpbench --quick control step)' if quick else ''}. {_accuracy_note()} "
        "The problems are yielded in sequence (scenario, then step) and optima.parquet "
        "links each one to its predecessor, for warm starts."
    )


_templates = jinja2.Environment(
    loader=jinja2.PackageLoader("rmpbench", "templates"),
    autoescape=False,  # Python source and Markdown, not HTML
    keep_trailing_newline=True,
    undefined=jinja2.StrictUndefined,
)


def _test_set_source(names: Sequence[str], stride: int, quick: bool, taus: dict[str, float]) -> str:
    """The test-set module (templates/rmp_streams.py.j2); every value as a Python literal."""
    return _templates.get_template("rmp_streams.py.j2").render(
        module=TEST_SET_MODULE,
        cls=TEST_SET_CLASS,
        scenarios="(" + ", ".join(map(json.dumps, names)) + ("," if len(names) == 1 else "") + ")",
        stride=repr(stride),
        quick=repr(quick),
        taus="{" + ", ".join(f"{json.dumps(k)}: {v!r}" for k, v in taus.items()) + "}",
        runtime=repr(RUNTIME_LIMIT),
        description=_wrapped(_describe(names, stride, quick, taus)),
    )


def _readme(
    names: Sequence[str],
    stride: int,
    quick: bool,
    taus: dict[str, float],
    count: int,
    optima: str,
) -> str:
    """The README.md of an export (templates/export_readme.md.j2)."""
    quick_note = ", the control step of `rmpbench run --quick`" if quick else ""
    intro = textwrap.fill(
        f"Written by `rmpbench export`: {count} QPs of repetitive motion planning for redundant "
        f"manipulators, one per kept control step ({_kept(stride)}{quick_note}) along the "
        "reference trajectory (the closed loop driven by the verified optima) of:",
        92,
    )
    return _templates.get_template("export_readme.md.j2").render(
        intro=intro,
        scenarios="\n".join(f"- `{s}`: control step τ = {taus[s]:g} s" for s in names),
        accuracy=textwrap.fill(_accuracy_note(), 92),
        module=TEST_SET_MODULE,
        cls=TEST_SET_CLASS,
        runtime=f"{RUNTIME_LIMIT:g}",
        optima=optima,
    )


__all__ = ["OPTIMA_COLUMNS", "export_streams", "problem_name", "safe_name"]

"""Scenarios: a robot, a closed path and the scheme's coefficients, read from TOML.

A scenario file (scenarios/<name>.toml)::

    [scenario]
    description = "the paper's four-petal path"
    T = 15.0          # duration [s]
    tau = 0.001       # control step τ [s]
    lambda = 4.0      # drift-free coefficient λ (eq. (4)); 0 turns the criterion off
    kappa = 0.0       # position feedback gain κ [1/s] (0 in the paper)
    # nu = 1.7        # ν of eq. (9) [1/s]; default: the bound of Remark 1
    # allow_small_nu = true   # accept a ν below Remark 1's bound (an error otherwise)
    # max_steps = 5000000     # allow more control steps than the limit (see below)

    [robot]
    name = "puma560"  # see rmpbench.robots.available_robots()
    params = { d6 = 0.05625 }
    # q0 = [...], q_min, q_max, qd_min, qd_max: optional overrides

    # or a robot from its URDF (the chain from link base to link tip; limits from the
    # URDF, overridden as above; the task is the position of the tip link's origin, or of
    # the point tip_xyz [m] fixed in the tip link):
    # [robot]
    # urdf = "robots/panda.urdf"   # relative to this file
    # base = "panda_link0"
    # tip = "panda_link8"
    # tip_xyz = [0.0, 0.0, 0.1034]
    # q0 = [...]

    [path]
    kind = "four_petals"   # four_petals | five_star | circle | figure_eight
    size = 0.1             # [m]
    plane = "xy"           # xy | xz | yz
    tilt_deg = 0.0

    # optional: the QP class of the task (rmpbench.task); default the equality form
    # [task]
    # form = "cost"        # equality | cost
    # weight = 1.0         # W, a number or one per task axis
    # damping = 1e-3       # H = JᵀWJ + damping·I (not lambda, the coefficient of eq. (4))

A scenario may not have more control steps round(T/τ) than ``max_steps`` of
solvers/run/scenario.toml (1 000 000 as shipped, 66 times the paper's 15 000; a closed loop
holds every step's arrays in memory): a longer one is refused when it is loaded, naming T, τ
and the limit. A scenario file that needs more says so itself with ``max_steps`` in its
[scenario] table.

A URDF named by a scenario travels with it: :func:`scenario_source` appends the URDF's text
to the scenario's bytes as a table ``[attached_urdf]`` (``path``, ``text``), so that a worker
reads the robot from the bytes it is sent, never from a file (and the run's fingerprint
covers the URDF). A scenario may carry its URDF so itself.

A scenario's name is its file's stem; it must pass :func:`rmpbench.naming.check_scenario_name`
(``__`` is allowed; no control characters, no leading ".", not only whitespace).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from rmpbench import robots as robot_catalogue
from rmpbench.data import check_keys, data_dir, parse_toml, read_toml
from rmpbench.errors import ConfigError
from rmpbench.naming import check_scenario_name
from rmpbench.paths import ClosedPath, make_path
from rmpbench.robots.chain import Robot
from rmpbench.robots.urdf_source import ATTACHED, attach_urdf, robot_from_urdf
from rmpbench.scheme import remark1_nu
from rmpbench.task import TaskForm, parse_task

_SCENARIO_KEYS = {
    "description",
    "T",
    "tau",
    "lambda",
    "kappa",
    "nu",
    "allow_small_nu",
    "max_steps",
}
_LIMIT_KEYS = ("q0", "q_min", "q_max", "qd_min", "qd_max")
_ROBOT_KEYS = {"name", "params", *_LIMIT_KEYS}
_URDF_ROBOT_KEYS = {"name", "urdf", "base", "tip", "tip_xyz", *_LIMIT_KEYS}
_PATH_KEYS = {"kind", "size", "plane", "tilt_deg"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name: the scenario's name (file stem).
        description: one line.
        robot: the robot with its limits and θ(0).
        path: the desired closed path, starting at f(θ(0)).
        T: duration [s]; tau: control step τ [s].
        lam: drift-free coefficient λ (eq. (4)); kappa: feedback gain κ [1/s].
        nu: ν of eq. (9) [1/s].
        source: the file it came from.
        max_steps: the most control steps round(T/τ) it may have (see the module docstring).
        task: the QP class of the task ([task]: the equality form by default, or the cost
            form with its weight W and damping; :mod:`rmpbench.task`).
    """

    name: str
    description: str
    robot: Robot
    path: ClosedPath
    T: float
    tau: float
    lam: float
    nu: float
    kappa: float
    source: str
    max_steps: int = 1_000_000
    task: TaskForm = field(default_factory=TaskForm)

    @property
    def steps(self) -> int:
        """Number of control steps, round(T / τ)."""
        return round(self.T / self.tau)

    def settings(self) -> dict[str, Any]:
        """The scalar settings, for reports."""
        return {
            "robot": self.robot.name,
            "path": self.path.kind,
            "T": self.T,
            "tau": self.tau,
            "lambda": self.lam,
            "nu": self.nu,
            "kappa": self.kappa,
            "steps": self.steps,
            **self.task.settings(),
        }


def available_scenarios() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(p.stem for p in data_dir("scenarios").glob("*.toml"))


def _number(where: str, table: str, key: str, value: Any, *, positive=False, nonneg=False):
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where}: [{table}] {key} must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ConfigError(f"{where}: [{table}] {key} must be finite, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{where}: [{table}] {key} must be positive, got {value!r}")
    if nonneg and value < 0:
        raise ConfigError(f"{where}: [{table}] {key} must be ≥ 0, got {value!r}")
    return value


@cache
def default_max_steps() -> int:
    """The most control steps a scenario may have unless it sets ``max_steps`` itself:
    ``[scenario] max_steps`` of solvers/run/scenario.toml."""
    path = data_dir("solvers") / "run" / "scenario.toml"
    value = read_toml(path).get("scenario", {}).get("max_steps")
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{path}: [scenario] max_steps must be an integer ≥ 1, got {value!r}")
    return value


def _max_steps(where: str, head: dict) -> int:
    if "max_steps" not in head:
        return default_max_steps()
    value = head["max_steps"]
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{where}: [scenario] max_steps must be an integer ≥ 1, got {value!r}")
    return value


def check_steps(where: str, T: float, tau: float, limit: int) -> None:
    """ValueError (naming ``where``, T, τ and the limit) when round(T/τ) > ``limit``."""
    steps = T / tau
    if np.isfinite(steps) and round(steps) <= limit:
        return
    count = f"{steps:.3g}" if np.isfinite(steps) else "too many"
    raise ConfigError(
        f"{where}: [scenario] T = {T:g} s at tau = {tau:g} s is {count} control steps, more "
        f"than the limit of {limit:,} (max_steps); a closed loop keeps every step in memory. "
        "Shorten T, lengthen tau, or set max_steps = N in the [scenario] table of the "
        "scenario file to allow more"
    )


def _table(where: str, raw: dict, name: str, allowed: set[str]) -> dict:
    table = raw.get(name)
    if table is None:
        raise ConfigError(f"{where}: missing table [{name}]")
    check_keys(where, name, table, sorted(allowed))
    return table


def _resolve(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    folder = ValueError(
        f"scenario: {str(path)!r} is a folder, not a scenario file (name a .toml file in it, "
        "or a packaged scenario)"
    )
    if path.suffix == ".toml":
        if path.is_dir():
            raise folder
        if not path.is_file():
            raise ConfigError(f"scenario: file {str(path)!r} does not exist")
        return path
    candidate = data_dir("scenarios") / f"{name_or_path}.toml"
    if str(name_or_path) and candidate.is_file():
        return candidate
    if str(name_or_path) and path.is_dir():
        raise folder
    raise ConfigError(
        f"scenario: unknown scenario {str(name_or_path)!r}; valid scenarios: "
        f"{', '.join(available_scenarios())} (or a path to a .toml file)"
    )


@dataclass(frozen=True)
class ScenarioSource:
    """A scenario file as read: its name (the file's stem), where it was found and its bytes
    (with the text of the URDF it names appended, see :func:`attach_urdf`).

    A run sends the bytes to its workers (no shared file system is needed) and hashes them
    into its settings fingerprint; case keys use ``name`` only, never the path.
    """

    name: str
    where: str
    data: bytes

    @property
    def sha256(self) -> str:
        """SHA-256 of the bytes sent (the file's, with the text of its URDF attached) (hex)."""
        return hashlib.sha256(self.data).hexdigest()

    @property
    def packaged(self) -> bool:
        """True for a scenario of the catalogue (scenarios/), False for a file given by path."""
        return Path(self.where).parent == data_dir("scenarios")

    def raw(self) -> dict:
        """The parsed TOML document (a fresh copy on every call)."""
        return parse_toml(self.data, self.where)

    def load(self, **overrides: Any) -> Scenario:
        """The validated scenario, with ``overrides`` as in :func:`load_scenario`."""
        return _from_raw(self.raw(), self.where, self.name, overrides)


def scenario_source(name_or_path: str | Path) -> ScenarioSource:
    """Read a packaged scenario by name, or a .toml file by (absolute or relative) path.

    Raises:
        ValueError: unknown name, missing file, a folder, or a file whose stem cannot be a
            scenario's name (rmpbench.naming).
    """
    path = _resolve(name_or_path)
    try:
        name = check_scenario_name(path.stem)
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"scenario: cannot read {str(path)!r}: {exc.strerror or exc}") from None
    return ScenarioSource(name=name, where=str(path), data=attach_urdf(data, str(path)))


def _scheme_values(where: str, head: dict, robot: Robot) -> dict[str, Any]:
    """T, τ, λ, κ, ν and max_steps of the [scenario] table by Scenario's field names,
    checked (ν against Remark 1's bound unless allow_small_nu; round(T/τ) against
    max_steps)."""
    T = _number(where, "scenario", "T", head.get("T", 15.0), positive=True)
    tau = _number(where, "scenario", "tau", head.get("tau", 1e-3), positive=True)
    if tau > T:
        raise ConfigError(f"{where}: [scenario] tau = {tau} is longer than T = {T}")
    max_steps = _max_steps(where, head)
    check_steps(where, T, tau, max_steps)
    lam = _number(where, "scenario", "lambda", head.get("lambda", 4.0), nonneg=True)
    kappa = _number(where, "scenario", "kappa", head.get("kappa", 0.0), nonneg=True)
    nu_min = remark1_nu(robot)
    nu = _number(where, "scenario", "nu", head.get("nu", nu_min), positive=True)
    allow_small = head.get("allow_small_nu", False)
    if not isinstance(allow_small, bool):
        raise ConfigError(f"{where}: [scenario] allow_small_nu must be true or false")
    if nu < nu_min * (1.0 - 1e-12) and not allow_small:
        raise ConfigError(
            f"{where}: [scenario] nu = {nu:g} is below Remark 1's bound {nu_min:.6g} "
            "(max_i (θ̇ᵢ⁺ − θ̇ᵢ⁻)/(θᵢ⁺ − θᵢ⁻)); set allow_small_nu = true to run it anyway"
        )
    return {"T": T, "tau": tau, "lam": lam, "kappa": kappa, "nu": nu, "max_steps": max_steps}


def _robot(where: str, raw: dict, rob: dict) -> Robot:
    """The robot of the [robot] table: a catalogue robot, or the chain of a URDF."""
    if "urdf" in rob:
        return robot_from_urdf(where, raw, rob)
    if "name" not in rob:
        raise ConfigError(f"{where}: [robot] is missing key 'name'")
    params = rob.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{where}: [robot] params must be a table")
    try:
        robot = robot_catalogue.get(str(rob["name"]), **params)
        limits = {k: rob[k] for k in _LIMIT_KEYS if k in rob}
        if limits:
            robot = robot.with_limits(**limits)
    except ValueError as exc:
        raise ConfigError(f"{where}: [robot] {exc}") from None
    return robot


def parse_scenario(raw: dict, where: str, name: str) -> Scenario:
    """Validate a parsed TOML document; errors name ``where``, the key and the problem."""
    unknown = set(raw) - {"scenario", "robot", "path", "task", ATTACHED}
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {sorted(unknown)}")
    head = _table(where, raw, "scenario", _SCENARIO_KEYS)
    urdf = isinstance(raw.get("robot"), dict) and "urdf" in raw["robot"]
    rob = _table(where, raw, "robot", _URDF_ROBOT_KEYS if urdf else _ROBOT_KEYS)
    pth = _table(where, raw, "path", _PATH_KEYS)
    robot = _robot(where, raw, rob)
    scheme = _scheme_values(where, head, robot)
    if "kind" not in pth:
        raise ConfigError(f"{where}: [path] is missing key 'kind'")
    size = pth.get("size")
    if size is not None:
        size = _number(where, "path", "size", size, positive=True)
    try:
        r0 = robot.fk(robot.q0)
        if robot.m == 2:
            r0 = np.array([r0[0], r0[1], 0.0])
        path = make_path(
            str(pth["kind"]),
            r0,
            scheme["T"],
            size=size,
            plane=str(pth.get("plane", "xy")),
            tilt_deg=_number(where, "path", "tilt_deg", pth.get("tilt_deg", 0.0)),
        )
    except ValueError as exc:
        raise ConfigError(f"{where}: [path] {exc}") from None
    return Scenario(
        name=name,
        description=str(head.get("description", "")),
        robot=robot,
        path=path,
        source=where,
        task=parse_task(where, raw.get("task"), robot.m),
        **scheme,
    )


_OVERRIDES = {"T", "tau", "lam", "lambda", "kappa", "nu", "q0", "allow_small_nu"}


def load_scenario(name_or_path: str | Path, **overrides: Any) -> Scenario:
    """Load a packaged scenario by name, or a .toml file by path, and validate it.

    ``overrides`` replace scenario values: T, tau, lam (or "lambda"), kappa, nu, q0,
    allow_small_nu.

    Raises:
        ValueError: unknown name or override, a missing file, a file that is not UTF-8 or not
            valid TOML, or an invalid value (the message names the file and the key).
    """
    unknown = set(overrides) - _OVERRIDES
    if unknown:
        raise ConfigError(
            f"overrides: unknown key(s) {sorted(unknown)}; allowed: {sorted(_OVERRIDES)}"
        )
    return scenario_source(name_or_path).load(**overrides)


def _from_raw(raw: dict, where: str, name: str, overrides: dict[str, Any]) -> Scenario:
    unknown = set(overrides) - _OVERRIDES
    if unknown:
        raise ConfigError(
            f"overrides: unknown key(s) {sorted(unknown)}; allowed: {sorted(_OVERRIDES)}"
        )
    head = raw.setdefault("scenario", {})
    if not isinstance(head, dict):
        raise ConfigError(f"{where}: [scenario] must be a table")
    for key, value in overrides.items():
        if key == "q0":
            raw.setdefault("robot", {})["q0"] = list(np.asarray(value, dtype=float))
        else:
            head["lambda" if key == "lam" else key] = value
    return parse_scenario(raw, where, name)


def with_changes(scenario: Scenario, *, allow_small_nu: bool = False, **changes: Any) -> Scenario:
    """A copy of ``scenario`` with T, tau, lam, kappa or nu changed (path rebuilt for T); a
    ν below Remark 1's bound is an error unless ``allow_small_nu``."""
    allowed = {"T", "tau", "lam", "kappa", "nu"}
    unknown = set(changes) - allowed
    if unknown:
        raise ConfigError(f"changes: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    bound = remark1_nu(scenario.robot)
    if "nu" in changes and float(changes["nu"]) < bound * (1.0 - 1e-12) and not allow_small_nu:
        raise ConfigError(
            f"nu: {changes['nu']!r} is below Remark 1's bound {bound:.6g}; pass "
            "allow_small_nu=True to run it anyway"
        )
    out = replace(scenario, **{k: float(v) for k, v in changes.items()})
    check_steps(f"scenario {scenario.name}", out.T, out.tau, out.max_steps)
    if "T" in changes:
        out = replace(out, path=replace(out.path, T=float(changes["T"])))
    return out

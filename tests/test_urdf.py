"""Robots from URDF: kinematics against roboticstoolbox-python, the DH case against an
independent DH product, the [robot] table, how the URDF travels, and the errors."""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from rmpbench import robots
from rmpbench.data import data_dir
from rmpbench.errors import ConfigError
from rmpbench.robots.urdf import urdf_robot
from rmpbench.scenario import load_scenario, scenario_source
from rmpbench.scenario_set import ScenarioSet

ROBOTS_DIR = data_dir("scenarios") / "robots"
#: (rtb model, base link, tip link, file shipped under scenarios/robots/)
MODELS = {
    "Panda": ("panda_link0", "panda_link8", "panda.urdf"),
    "LBR": ("base_link", "tool0", "lbr_iiwa_14_r820.urdf"),
}


@pytest.fixture(scope="module")
def rtb():
    return pytest.importorskip("roboticstoolbox")


@pytest.fixture(scope="module")
def rtb_urdf(rtb, tmp_path_factory):
    """Each model's URDF text as roboticstoolbox expands it from rtb-data's xacro (its own
    loader's output, caught on its way to the parser), written to a file, and the model."""
    from roboticstoolbox.models.URDF import URDFRobot as loader

    out, parse = {}, loader._parse_urdf
    for name in MODELS:
        caught = []

        def spy(text, source="<URDF text>", caught=caught):
            caught.append(text)
            return parse(text, source=source)

        loader._parse_urdf = spy
        try:
            model = getattr(rtb.models.URDF, name)()
        finally:
            loader._parse_urdf = parse
        path = tmp_path_factory.mktemp("urdf") / f"{name}.urdf"
        path.write_text(caught[-1])
        out[name] = (path, model)
    return out


def _worst(ours, theirs, base: str, tip: str, offset=None) -> tuple[float, float, float]:
    """The worst position, rotation-matrix and position-Jacobian differences over 50
    seeded configurations within the limits."""
    from spatialmath import SE3

    tool = None if offset is None else SE3(*offset)
    rng = np.random.default_rng(29)
    worst = np.zeros(3)
    for _ in range(50):
        q = rng.uniform(ours.q_min, ours.q_max)
        pos, J = ours.fk_jacobian(q)
        T = ours.pose(q)
        ref = theirs.fkine(q, start=base, end=tip, tool=tool).A
        Jref = theirs.jacob0(q, start=base, end=tip, tool=tool)[:3]
        diffs = (
            np.abs(pos - ref[:3, 3]).max(),
            np.abs(T[:3, :3] - ref[:3, :3]).max(),
            np.abs(J - Jref).max(),
        )
        worst = np.maximum(worst, diffs)
        assert np.array_equal(T[:3, 3], pos)  # one walk for the pose and the position
    return tuple(float(w) for w in worst)


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("source", ["rtb loader", "shipped file"])
def test_chain_matches_robotics_toolbox(rtb_urdf, name, source):
    base, tip, shipped = MODELS[name]
    path, model = rtb_urdf[name]
    file = path if source == "rtb loader" else ROBOTS_DIR / shipped
    ours = urdf_robot(file.read_text(), str(file), base, tip)
    assert ours.n == model.n == 7
    # the Panda's origins are rotations about x (the DH-like walk), the iiwa's y axes make
    # its origins general (the general walk): both walks are checked
    assert ours.chain().general == (name == "LBR")
    assert np.array_equal(ours.q_min, model.qlim[0]) and np.array_equal(ours.q_max, model.qlim[1])
    worst = _worst(ours, model, base, tip)
    print(
        f"{name} ({source}): worst position {worst[0]:.2e} m, rotation {worst[1]:.2e}, "
        f"Jacobian {worst[2]:.2e} m/rad over 50 q"
    )
    assert max(worst) <= 1e-12, worst


def test_tip_offset_is_a_point_of_the_tip_link(rtb_urdf):
    base, tip, shipped = MODELS["Panda"]
    _, model = rtb_urdf["Panda"]
    file = ROBOTS_DIR / shipped
    ours = urdf_robot(file.read_text(), str(file), base, tip, tip_xyz=(0.01, -0.02, 0.1034))
    assert max(_worst(ours, model, base, tip, offset=(0.01, -0.02, 0.1034))) <= 1e-12


def test_velocity_limits_are_the_urdf_ones(rtb_urdf):
    """The Panda's joint-velocity limits are those roboticstoolbox types in by hand."""
    ours = load_scenario("panda_four_petals").robot
    assert np.array_equal(ours.qd_max, rtb_urdf["Panda"][1].qdlim[:7])
    assert np.array_equal(ours.qd_min, -ours.qd_max)


def _dh_frames(dh: np.ndarray, q: np.ndarray):
    """Standard DH, composed as 4×4 matrices: the frames T₀ … T_n."""
    frames = [np.eye(4)]
    for (d, a, alpha, offset), qi in zip(dh, q, strict=True):
        ct, st = np.cos(qi + offset), np.sin(qi + offset)
        ca, sa = np.cos(alpha), np.sin(alpha)
        A = np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0, sa, ca, d],
                [0, 0, 0, 1],
            ]
        )
        frames.append(frames[-1] @ A)
    return frames


def test_puma560_chain_is_its_dh_product():
    """FK, pose and Jacobian of the PUMA560's chain against the DH matrices multiplied out
    (Jacobian column i: z_{i−1} × (p_e − p_{i−1}))."""
    puma = robots.puma560()
    dh = np.array(
        [
            [0, 0, np.pi / 2, 0],
            [0, 0.4318, 0, 0],
            [0.15005, 0.0203, -np.pi / 2, 0],
            [0.4318, 0, np.pi / 2, 0],
            [0, 0, -np.pi / 2, 0],
            [0.05625, 0, 0, 0],
        ]
    )
    rng = np.random.default_rng(5)
    for _ in range(100):
        q = rng.uniform(puma.q_min, puma.q_max)
        frames = _dh_frames(dh, q)
        p_e = frames[-1][:3, 3]
        J = np.column_stack([np.cross(F[:3, 2], p_e - F[:3, 3]) for F in frames[:-1]])
        pos, jac = puma.fk_jacobian(q)
        assert np.abs(pos - p_e).max() <= 1e-15
        assert np.abs(jac - J).max() <= 1e-15
        assert np.abs(puma.pose(q) - frames[-1]).max() <= 1e-15


def test_puma560_loop_is_the_dh_codes_to_the_bit():
    """A closed loop of the whole four-petal path (300 steps of 25 ms) against the one the
    DH code gave (recorded before the chain became general: tests/data)."""
    from rmpbench.registry import available_solvers
    from rmpbench.tracking import track

    if "quadprog" not in available_solvers():
        pytest.skip("quadprog is not installed")
    ref = np.load(Path(__file__).parent / "data" / "puma560_four_petals_dh.npz")
    traj = track(load_scenario("four_petals", T=7.5, tau=0.025), "quadprog", tier="python-api")
    assert not traj.message
    assert np.array_equal(traj.theta, ref["theta"])
    assert np.array_equal(traj.r_actual, ref["r_actual"])


def _rodrigues(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _rpy(r, p, y):
    return _rodrigues((0, 0, 1), y) @ _rodrigues((0, 1, 0), p) @ _rodrigues((1, 0, 0), r)


#: A chain with fixed joints, tilted and negative axes, a prismatic and a continuous joint.
TOY = """<robot name="toy">
  <link name="world"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
  <link name="e"/><link name="f"/><link name="side"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="a"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/></joint>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.4" rpy="0 0.5 0"/><axis xyz="1 1 0"/>
    <limit lower="-2" upper="2" velocity="1.5"/></joint>
  <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0.3 0 0" rpy="0.2 0 -0.7"/><axis xyz="0 -1 0"/>
    <limit lower="-0.2" upper="0.3" velocity="0.5"/></joint>
  <joint name="bend" type="fixed"><parent link="c"/><child link="d"/>
    <origin xyz="0 0.1 0" rpy="1.5707963267948966 0 0"/></joint>
  <joint name="j3" type="continuous"><parent link="d"/><child link="e"/>
    <origin xyz="0.25 0 0.05"/><axis xyz="0 0 -1"/><limit velocity="2"/></joint>
  <joint name="j4" type="revolute"><parent link="e"/><child link="f"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.4"/><axis xyz="0.2 -0.3 0.9"/>
    <limit lower="-1" upper="1" velocity="1"/></joint>
  <joint name="off" type="fixed"><parent link="a"/><child link="side"/></joint>
</robot>"""

#: (origin xyz, origin rpy, kind, axis) of the toy's joints from world to f
TOY_JOINTS = [
    ((0.1, 0.2, 0.3), (0.1, 0.2, 0.3), "fixed", None),
    ((0, 0, 0.4), (0, 0.5, 0), "revolute", (1, 1, 0)),
    ((0.3, 0, 0), (0.2, 0, -0.7), "prismatic", (0, -1, 0)),
    ((0, 0.1, 0), (np.pi / 2, 0, 0), "fixed", None),
    ((0.25, 0, 0.05), (0, 0, 0), "revolute", (0, 0, -1)),
    ((0, 0, 0.2), (0, 0, 0.4), "revolute", (0.2, -0.3, 0.9)),
]


def _toy_pose(q, tip_xyz=(0, 0, 0)):
    """The URDF's own product: origin, then Rot(axis, q) or Trans(q·axis), joint by joint."""
    T, k = np.eye(4), 0
    for xyz, rpy, kind, axis in TOY_JOINTS:
        F = np.eye(4)
        F[:3, :3], F[:3, 3] = _rpy(*rpy), xyz
        M = np.eye(4)
        if kind == "revolute":
            M[:3, :3] = _rodrigues(axis, q[k])
        elif kind == "prismatic":
            M[:3, 3] = q[k] * np.asarray(axis, float) / np.linalg.norm(axis)
        k += kind != "fixed"
        T = T @ F @ M
    return T @ np.vstack([np.column_stack([np.eye(3), tip_xyz]), [0, 0, 0, 1]])


def test_general_chain_against_the_urdf_product():
    limits = {"q_min": [-2, -0.2, -3, -1], "q_max": [2, 0.3, 3, 1]}
    toy = urdf_robot(TOY, "toy.urdf", "world", "f", tip_xyz=(0.05, 0.0, 0.1), **limits)
    assert toy.chain().general and list(toy.prismatic) == [False, True, False, False]
    assert np.array_equal(toy.qd_max, [1.5, 0.5, 2.0, 1.0])
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(30):
        q = rng.uniform(toy.q_min, toy.q_max)
        T = _toy_pose(q, (0.05, 0.0, 0.1))
        pos, J = toy.fk_jacobian(q)
        assert np.abs(pos - T[:3, 3]).max() <= 1e-14
        assert np.abs(toy.pose(q) - T).max() <= 1e-14
        fd = np.column_stack(
            [
                (_toy_pose(q + h * e, (0.05, 0, 0.1)) - _toy_pose(q - h * e, (0.05, 0, 0.1)))[:3, 3]
                / (2 * h)
                for e in np.eye(4)
            ]
        )
        assert np.abs(J - fd).max() <= 1e-8


def _bad(tmp_path: Path, urdf: str, base="world", tip="f", extra="") -> Path:
    (tmp_path / "arm.urdf").write_text(urdf)
    scenario = tmp_path / "bad.toml"
    scenario.write_text(
        f'[scenario]\nT = 1.0\n[robot]\nurdf = "arm.urdf"\nbase = "{base}"\ntip = "{tip}"\n'
        f"q_min = [-2, -0.2, -3, -1]\nq_max = [2, 0.3, 3, 1]\n{extra}"
        '[path]\nkind = "circle"\nsize = 0.01\n'
    )
    return scenario


@pytest.mark.parametrize(
    ("urdf", "base", "tip", "message"),
    [
        (TOY.replace("</robot>", ""), "world", "f", r"not a readable URDF"),
        ("<robot", "world", "f", r"not a readable URDF"),
        (TOY, "world", "hand", r"no link named 'hand' \(tip\)"),
        (TOY, "ground", "f", r"no link named 'ground' \(base\)"),
        (TOY, "b", "side", r"link 'side' \(tip\) is not below link 'b' \(base\)"),
        (
            TOY.replace('name="j2" type="prismatic"', 'name="j2" type="floating"'),
            "world",
            "f",
            r"joint 'j2' between 'world' and 'f' is 'floating'",
        ),
        (
            TOY.replace('name="j3" type="continuous"', 'name="j3" type="planar"'),
            "world",
            "f",
            r"joint 'j3' between 'world' and 'f' is 'planar'",
        ),
    ],
    ids=["cut", "not-xml", "no-tip", "no-base", "tip-elsewhere", "floating", "planar"],
)
def test_bad_urdf_names_the_file_and_the_element(tmp_path, urdf, base, tip, message):
    scenario = _bad(tmp_path, urdf, base, tip)
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(scenario)
    assert str(scenario) in str(info.value) and "urdf = 'arm.urdf'" in str(info.value)


def test_missing_limits_and_files_are_config_errors(tmp_path):
    scenario = _bad(tmp_path, TOY)
    scenario.write_text(scenario.read_text().replace("q_min = [-2, -0.2, -3, -1]\n", ""))
    with pytest.raises(ConfigError, match=r"joint\(s\) j3 have no q_min in the URDF"):
        load_scenario(scenario)
    (tmp_path / "arm.urdf").unlink()
    with pytest.raises(ConfigError, match=r"bad.toml: \[robot\] urdf = 'arm.urdf': cannot read"):
        load_scenario(scenario)
    with pytest.raises(ConfigError, match=r"q0: expected 4 values"):
        urdf_robot(TOY, "toy.urdf", "world", "f", q0=[0, 0], q_min=[-1] * 4, q_max=[1] * 4)


def test_limits_from_the_urdf_and_overrides():
    panda = load_scenario("panda_four_petals").robot
    text = (ROBOTS_DIR / "panda.urdf").read_text()
    plain = urdf_robot(text, "panda.urdf", "panda_link0", "panda_link8")
    assert np.array_equal(panda.q_min, plain.q_min) and np.array_equal(panda.q0[3], -2.2)
    tight = urdf_robot(
        text, "panda.urdf", "panda_link0", "panda_link8", qd_max=np.full(7, 1.0), q0=panda.q0
    )
    assert np.array_equal(tight.qd_max, np.ones(7)) and np.array_equal(tight.qd_min, plain.qd_min)


def _scenario_with_urdf(tmp_path: Path) -> Path:
    folder = tmp_path / "cell"
    (folder / "robots").mkdir(parents=True)
    shutil.copy(ROBOTS_DIR / "lbr_iiwa_14_r820.urdf", folder / "robots" / "iiwa.urdf")
    text = (data_dir("scenarios") / "panda_four_petals.toml").read_text()
    text = text.replace('"robots/panda.urdf"', '"robots/iiwa.urdf"')
    text = text.replace('"panda_link0"', '"base_link"').replace('"panda_link8"', '"tool0"')
    (folder / "iiwa_petals.toml").write_text(text.replace("-2.2, 0.0, 2.0", "-1.9, 0.0, 1.5"))
    return folder / "iiwa_petals.toml"


def test_the_urdf_travels_with_the_scenario(tmp_path):
    """What a run sends its workers (ScenarioSet.sources, pickled) builds the robot after
    the URDF file is gone, and the source's hash covers the URDF."""
    path = _scenario_with_urdf(tmp_path)
    direct = load_scenario(path)
    sources = ScenarioSet([str(path)]).sources()
    assert b"[attached_urdf]" in sources["iiwa_petals"].data
    sha = sources["iiwa_petals"].sha256
    shipped = pickle.loads(pickle.dumps(sources))
    shutil.rmtree(path.parent / "robots")
    worker = shipped["iiwa_petals"].load()
    assert worker.robot.name == "kuka_lbr_iiwa_14_r820"
    q = np.linspace(-0.5, 0.5, 7)
    assert np.array_equal(worker.robot.fk_jacobian(q)[1], direct.robot.fk_jacobian(q)[1])
    assert np.array_equal(worker.path.r0, direct.path.r0)
    (path.parent / "robots").mkdir()
    changed = TOY.replace("toy", "kuka_lbr_iiwa_14_r820")
    (path.parent / "robots" / "iiwa.urdf").write_text(changed)
    assert scenario_source(path).sha256 != sha


def test_a_catalogue_scenario_without_urdf_is_sent_as_its_bytes():
    source = scenario_source("four_petals")
    assert source.data == (data_dir("scenarios") / "four_petals.toml").read_bytes()


def test_catalogue_panda_starts_at_its_flange(rtb_urdf):
    sc = load_scenario("panda_four_petals")
    model = rtb_urdf["Panda"][1]
    flange = model.fkine(sc.robot.q0, start="panda_link0", end="panda_link8").t
    assert np.abs(sc.path.r0 - flange).max() <= 1e-12
    assert sc.robot.m == 3 and sc.robot.n == 7


def test_every_robot_gives_the_compiled_loop_the_same_types_so_one_compile_serves_all():
    """A URDF robot's limits were strided columns of its limit table: numba typed them
    apart from a DH robot's and compiled every solver's loop again in the timed case."""
    from numba import typeof

    from rmpbench.compiled.bundles import robot_bundle, scheme_bundle
    from rmpbench.scenario import available_scenarios
    from rmpbench.stream import reference_arrays

    examples = Path(__file__).resolve().parents[1] / "examples" / "scenarios"
    names = [*available_scenarios(), *sorted(str(p) for p in examples.glob("*.toml"))]
    assert any("panda" in n for n in names) and any("iiwa" in n for n in names)

    def types(sc):
        args = (robot_bundle(sc.robot), scheme_bundle(sc), *reference_arrays(sc)[1:])
        return tuple(typeof(a) for a in args)

    dh = types(load_scenario("five_star"))
    for name in names:
        assert types(load_scenario(name)) == dh, name

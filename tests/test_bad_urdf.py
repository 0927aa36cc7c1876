"""URDFs that mmac must reject with a URDFError naming the file and the link or joint
at fault (never a NaN later, never a bare parser or Pinocchio traceback), plus the
unknown-name and locked-joint errors of load_robot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import mmac

GOOD_INERTIAL = """
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.015"/>
    </inertial>"""


def inertial(mass="1.0", ixx="0.01", iyy="0.012", izz="0.015", ixy="0", ixz="0", iyz="0", xyz="0.1 0 0"):
    return f"""
    <inertial>
      <origin xyz="{xyz}" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>
    </inertial>"""


def arm(
    link1=GOOD_INERTIAL,
    link2=GOOD_INERTIAL,
    type1="revolute",
    type2="revolute",
    axis1="0 0 1",
    axis2="0 1 0",
    extra="",
):
    """A two-joint arm base -> link1 -> link2 -> (fixed) tool, with replaceable parts."""
    limit = '<limit lower="-3" upper="3" effort="10" velocity="5"/>'
    return f"""<?xml version="1.0"?>
<robot name="bad_arm">
  <link name="base"/>
  <joint name="shoulder" type="{type1}">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="{axis1}"/>
    {limit}
  </joint>
  <link name="link1">{link1}
  </link>
  <joint name="elbow" type="{type2}">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="{axis2}"/>
    {limit}
  </joint>
  <link name="link2">{link2}
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>{extra}
</robot>
"""


def write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def expect_urdf_error(path, *, link=None, joint=None, **kw) -> mmac.URDFError:
    with pytest.raises(mmac.URDFError) as info:
        mmac.load_robot(path, **kw)
    err = info.value
    msg = str(err)
    assert str(path) in msg, msg
    assert err.path is not None and Path(err.path) == Path(path)
    if link is not None:
        assert err.link == link, msg
        assert f"'{link}'" in msg, msg
    if joint is not None:
        assert err.joint == joint, msg
        assert f"'{joint}'" in msg, msg
    return err


# ------------------------------------------------------------------ the template is fine
def test_template_loads(tmp_path):
    robot = mmac.load_robot(write(tmp_path, arm()))
    assert robot.joint_names == ["shoulder", "elbow"]
    assert robot.link_names == ["link1", "link2"]


# ------------------------------------------------------------------ masses and inertias
def test_moving_link_without_inertial(tmp_path):
    expect_urdf_error(write(tmp_path, arm(link2="")), link="link2")


def test_moving_link_with_zero_mass(tmp_path):
    err = expect_urdf_error(write(tmp_path, arm(link2=inertial(mass="0", ixx="0", iyy="0", izz="0"))), link="link2")
    assert "massless" in str(err) and err.joint == "elbow"
    assert "link 'tool' has no <inertial> tag, link 'link2' has zero mass" in str(err)


def test_zero_mass_link_whose_child_carries_mass_is_fine(tmp_path):
    """link1 weighs nothing, but link2 (0.4 m from the shoulder's axis) gives the shoulder
    inertia: the mass matrix is regular, so the arm is valid."""
    robot = mmac.load_robot(write(tmp_path, arm(link1=inertial(mass="0", ixx="0", iyy="0", izz="0"))))
    assert np.linalg.eigvalsh(robot.mass_matrix(np.zeros(2)))[0] > 1e-3


def test_massless_link_with_massless_fixed_child(tmp_path):
    """The tool (fixed child of link2) has no mass either: the moving body is massless."""
    expect_urdf_error(write(tmp_path, arm(link2="")), link="link2")


def test_massless_link_with_massive_fixed_child_is_fine(tmp_path):
    """Mass carried by a fixed child counts: the merged body is a valid body."""
    text = arm(link2="").replace('<link name="tool"/>', f'<link name="tool">{GOOD_INERTIAL}\n  </link>')
    robot = mmac.load_robot(write(tmp_path, text))
    assert robot.link_names == ["link1", "link2"]
    assert robot.dynamic_parameters()[10] == pytest.approx(1.0)


def test_negative_mass(tmp_path):
    err = expect_urdf_error(write(tmp_path, arm(link2=inertial(mass="-1.0"))), link="link2")
    assert "negative" in str(err)


def test_nan_mass(tmp_path):
    expect_urdf_error(write(tmp_path, arm(link1=inertial(mass="nan"))), link="link1")


def test_infinite_inertia(tmp_path):
    expect_urdf_error(write(tmp_path, arm(link1=inertial(izz="inf"))), link="link1")


def test_triangle_inequality(tmp_path):
    err = expect_urdf_error(write(tmp_path, arm(link2=inertial(ixx="1", iyy="1", izz="3"))), link="link2")
    assert "triangle" in str(err)


def test_triangle_inequality_rotated_tensor(tmp_path):
    """Principal moments (1, 1, 3) of a tensor given in a rotated frame (not diagonal)."""
    # R = rotation by 45° about z of diag(1, 3, 1): [[2, -1, 0], [-1, 2, 0], [0, 0, 1]]
    err = expect_urdf_error(
        write(tmp_path, arm(link1=inertial(ixx="2", iyy="2", izz="1", ixy="-1"))), link="link1"
    )
    assert "triangle" in str(err)


def test_not_positive_semidefinite(tmp_path):
    expect_urdf_error(write(tmp_path, arm(link2=inertial(ixx="0.01", iyy="0.01", izz="-0.01"))), link="link2")


def tool_with(inertial_xml: str) -> str:
    """The template arm whose fixed tool (merged into link2) carries ``inertial_xml``."""
    return arm().replace('<link name="tool"/>', f'<link name="tool">{inertial_xml}\n  </link>')


def test_round_off_inertia_is_zero(tmp_path):
    """iCub's head: a point mass whose tensor is zero but for ixz = 2.4e-35, principal
    moments ±2.4e-35. Relative to the arm's inertias (0.01 kg m²) that is round-off, far
    below INERTIA_ROUNDOFF times the arm's inertia scale: the tensor is zero and loads."""
    robot = mmac.load_robot(write(tmp_path, tool_with(inertial(ixx="0", iyy="0", izz="0", ixz="2.40741e-35"))))
    assert robot.joint_names == ["shoulder", "elbow"]
    from mmac.validation import INERTIA_ROUNDOFF

    assert 2.4e-35 < INERTIA_ROUNDOFF * 0.01 < 1e-15


@pytest.mark.parametrize(("moments", "word"), [(("-1e-12", "1e-12", "1e-12"), "semi-definite"),
                                              (("1e-12", "1e-12", "3e-12"), "triangle")])
def test_small_but_real_inertia_errors_are_refused(tmp_path, moments, word):
    """The tolerance is round-off of the robot's scale, not of the link's: a tensor of
    1e-12 kg m² that is negative or breaks the triangle inequality is still refused."""
    ixx, iyy, izz = moments
    err = expect_urdf_error(write(tmp_path, tool_with(inertial(ixx=ixx, iyy=iyy, izz=izz))), link="tool")
    assert word in str(err)


BAD = inertial(ixx="1", iyy="1", izz="3")  # breaks the triangle inequality
WELDED_BASE = '<link name="base">' + BAD + "\n  </link>"


def test_links_welded_to_the_world_are_not_checked(tmp_path):
    """anymal's, b1's, go1's dummy base (moments [-2e-22, 8.5e-23, 3e-6]) is the root of a
    fixed-base model: no joint moves it, its inertia enters no dynamics, so it is not
    checked. The same inertia on a link that moves is refused, also when it only rides
    on the moving body through a fixed joint (its inertia merges into the body)."""
    base = arm().replace('<link name="base"/>', WELDED_BASE)
    robot = mmac.load_robot(write(tmp_path, base))
    assert robot.joint_names == ["shoulder", "elbow"]
    dummy = inertial(ixx="-1.99283e-22", iyy="8.51804e-23", izz="3e-6")
    mmac.load_robot(write(tmp_path, arm().replace('<link name="base"/>', f'<link name="base">{dummy}\n  </link>'), "d.urdf"))
    # a sensor fixed to the base is welded to the world too
    sensor = ('\n  <joint name="imu_joint" type="fixed"><parent link="base"/><child link="imu"/></joint>'
              f'\n  <link name="imu">{BAD}\n  </link>')
    mmac.load_robot(write(tmp_path, arm(extra=sensor), "sensor.urdf"))
    assert "triangle" in str(expect_urdf_error(write(tmp_path, arm(link2=BAD), "moving.urdf"), link="link2"))
    assert "triangle" in str(expect_urdf_error(write(tmp_path, tool_with(BAD), "tool.urdf"), link="tool"))


def test_locked_joints_weld_links_to_the_world(tmp_path):
    """Locking the shoulder welds link1 to the world (Pinocchio's buildReducedModel merges
    it into the universe): a bad inertia there no longer matters. Locking the elbow
    instead welds link2 to link1, which moves: link2's inertia merges into it and is
    checked."""
    path = write(tmp_path, arm(link1=BAD))
    expect_urdf_error(path, link="link1")
    robot = mmac.load_robot(path, locked_joints=("shoulder",))
    assert robot.joint_names == ["elbow"]
    err = expect_urdf_error(write(tmp_path, arm(link2=BAD), "elbow.urdf"), link="link2", locked_joints=("elbow",))
    assert "triangle" in str(err)


def test_inertia_without_mass(tmp_path):
    expect_urdf_error(write(tmp_path, arm(link2=GOOD_INERTIAL, link1=inertial(mass="0"))), link="link1")


def test_non_pd_merged_body(tmp_path):
    """link2 and its fixed child are both thin rods along x, on the x axis: each is a
    valid (semi-definite) idealized link, but the merged moving body has no moment about
    x, so its inertia tensor is singular."""
    rod = inertial(ixx="0", iyy="0.01", izz="0.01", xyz="0.1 0 0")
    text = arm(link2=rod).replace('<link name="tool"/>', f'<link name="tool">{rod}\n  </link>')
    err = expect_urdf_error(write(tmp_path, text), link="link2")
    assert "positive definite" in str(err)


def test_huge_mass_is_named_by_the_mass_matrix_not_the_inertia_tensor(tmp_path):
    """A 1e160 kg link: its inertia about the centre of mass is checked as given (not
    recovered from the joint-frame parameters, where m c² would swamp it), so the error
    is the arm's mass matrix, not a spurious "not positive definite" tensor."""
    err = expect_urdf_error(write(tmp_path, arm(link1=inertial(mass="1e160", xyz="0.1 0 0"))))
    assert "mass matrix" in str(err) and "inertia tensor" not in str(err), str(err)


def test_point_mass_link(tmp_path):
    """A point mass (zero tensor) alone is not a body Pinocchio can carry on a joint."""
    expect_urdf_error(write(tmp_path, arm(link2=inertial(ixx="0", iyy="0", izz="0"))), link="link2")


# ------------------------------------------------------------------ joints and structure
def test_zero_joint_axis(tmp_path):
    err = expect_urdf_error(write(tmp_path, arm(axis2="0 0 0")), joint="elbow")
    assert "axis" in str(err)


def test_nan_joint_axis(tmp_path):
    expect_urdf_error(write(tmp_path, arm(axis1="nan 0 1")), joint="shoulder")


@pytest.mark.parametrize("jtype", ["floating", "planar"])
def test_unsupported_joint_type(tmp_path, jtype):
    err = expect_urdf_error(write(tmp_path, arm(type2=jtype)), joint="elbow")
    assert jtype in str(err)


def test_dangling_link(tmp_path):
    extra = f'\n  <link name="orphan">{GOOD_INERTIAL}\n  </link>'
    err = expect_urdf_error(write(tmp_path, arm(extra=extra)), link="orphan")
    assert "dangling" in str(err)


def test_joint_to_unknown_link(tmp_path):
    text = arm().replace('<child link="tool"/>', '<child link="nowhere"/>')
    expect_urdf_error(write(tmp_path, text), joint="tool_joint")


def test_link_with_two_parents(tmp_path):
    extra = """
  <joint name="second_parent" type="fixed">
    <parent link="base"/>
    <child link="link2"/>
  </joint>"""
    expect_urdf_error(write(tmp_path, arm(extra=extra)), link="link2")


def test_no_moving_joint(tmp_path):
    expect_urdf_error(write(tmp_path, arm(type1="fixed", type2="fixed")))


# ------------------------------------------------------------------ files and names
@pytest.mark.parametrize(
    "cut",
    [
        pytest.param(lambda t: t[:-40], id="truncated"),  # yourdfpy alone would recover a partial tree
        pytest.param(lambda t: t[:-10], id="no-closing-robot"),
        pytest.param(lambda t: t.replace("</joint>", "</joinx>", 1), id="mismatched-tag"),
        pytest.param(lambda t: t.replace('name="elbow"', 'name="elbow', 1), id="unterminated-attribute"),
    ],
)
def test_malformed_xml(tmp_path, cut):
    path = write(tmp_path, cut(arm()), name="broken.urdf")
    err = expect_urdf_error(path)
    # the words must be in the message proper, not just in pytest's tmp path
    message = str(err).replace(str(path), "<path>")
    assert message.startswith("<path>: ")
    assert "malformed" in message and "XML" in message, message


def test_not_a_robot(tmp_path):
    path = write(tmp_path, '<?xml version="1.0"?>\n<html><body/></html>\n', name="page.urdf")
    err = expect_urdf_error(path)
    assert "robot" in str(err).replace(str(path), "<path>")


def test_missing_file(tmp_path):
    path = tmp_path / "does_not_exist.urdf"
    err = expect_urdf_error(path)
    assert "no such" in str(err).replace(str(path), "<path>")


def test_unknown_robot_name():
    with pytest.raises(mmac.UnknownRobotError) as info:
        mmac.load_robot("no_such_robot")
    msg = str(info.value)
    assert "no_such_robot" in msg
    for name in ("panda", "ur5", "thesis_2link"):
        assert name in msg
    assert isinstance(info.value, KeyError)  # also a KeyError, as a lookup failure
    assert not msg.startswith("'")  # not KeyError's quoted repr


def test_available_robots_all_listed():
    names = mmac.available_robots()
    assert {"panda", "ur5", "thesis_2link", "double_pendulum_continuous"} <= set(names)


def test_lock_unknown_joint(tmp_path):
    path = write(tmp_path, arm())
    err = expect_urdf_error(path, joint="wrist", locked_joints=("wrist",))
    assert "lock" in str(err)


def test_lock_the_same_joint_twice():
    """Found by the slow fuzz: Pinocchio's reduction raised a bare ValueError."""
    with pytest.raises(mmac.ConfigurationError, match="joint 'panda_finger_joint1' is listed more than once"):
        mmac.load_robot("panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2", "panda_finger_joint1"))


def test_lock_unknown_joint_named_robot():
    with pytest.raises(mmac.URDFError) as info:
        mmac.load_robot("panda", locked_joints=("panda_finger_joint1", "panda_finger_joint2", "panda_joint8"))
    assert info.value.joint == "panda_joint8"
    assert "panda_joint8" in str(info.value)


def test_mimic_joint_must_be_locked():
    """Panda's second finger mimics the first: unlocked, it is rejected by name."""
    with pytest.raises(mmac.URDFError) as info:
        mmac.load_robot("panda")
    assert info.value.joint == "panda_finger_joint2"
    assert "mimic" in str(info.value)


def test_mimic_on_a_fixed_joint_is_ignored(tmp_path):
    """A <mimic> on a fixed joint (Talos's grippers) follows nothing: Pinocchio ignores it,
    so does mmac; the fixed child still merges into the moving body. Locking the fixed
    joint is refused as what it is, not as an unknown joint."""
    mimic = '<origin xyz="0.2 0 0" rpy="0 0 0"/>\n    <mimic joint="shoulder" multiplier="1" offset="0"/>'
    text = arm(link2=GOOD_INERTIAL).replace('<origin xyz="0.2 0 0" rpy="0 0 0"/>', mimic, 1)
    assert text.count("<mimic") == 1
    path = write(tmp_path, text)
    robot = mmac.load_robot(path)
    assert robot.joint_names == ["shoulder", "elbow"]
    err = expect_urdf_error(path, joint="tool_joint", locked_joints=("tool_joint",))
    assert "fixed joint" in str(err) and "unknown" not in str(err)
    moving = text.replace('name="tool_joint" type="fixed"', 'name="tool_joint" type="revolute"').replace(
        mimic, mimic + '\n    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>')
    assert "mimic" in str(expect_urdf_error(write(tmp_path, moving, "moving.urdf"), joint="tool_joint"))


def test_lock_every_joint(tmp_path):
    expect_urdf_error(write(tmp_path, arm()), locked_joints=("shoulder", "elbow"))


def test_locking_makes_a_massless_body_valid(tmp_path):
    """link1 carries no mass itself; locking the elbow merges link2 into it."""
    robot = mmac.load_robot(write(tmp_path, arm(link1="")), locked_joints=("elbow",))
    assert robot.joint_names == ["shoulder"]
    assert robot.dynamic_parameters()[0] == pytest.approx(1.0)


def test_lock_fixed_joint(tmp_path):
    """A fixed joint is not a moving joint that can be locked."""
    err = expect_urdf_error(write(tmp_path, arm()), joint="tool_joint", locked_joints=("tool_joint",))
    assert "shoulder" in str(err) and "elbow" in str(err)  # the lockable joints are listed


# ------------------------------------------------------------------ bad parameters of a loaded robot
def test_with_parameters_rejects_unphysical_bodies(tmp_path):
    robot = mmac.load_robot(write(tmp_path, arm()))
    pi = robot.dynamic_parameters()
    pi[10] = -1.0  # link2.m
    with pytest.raises(mmac.URDFError) as info:
        robot.with_parameters(pi)
    assert info.value.link == "link2" and "mass" in str(info.value)
    pi = robot.dynamic_parameters()
    pi[4] = 100.0  # link1.Ixx: principal moments break the triangle inequality
    with pytest.raises(mmac.URDFError) as info:
        robot.with_parameters(pi)
    assert info.value.link == "link1" and "triangle" in str(info.value)
    pi = robot.dynamic_parameters()
    pi[19] = float("nan")
    with pytest.raises((mmac.URDFError, mmac.ShapeError)):
        robot.with_parameters(pi)


@pytest.mark.parametrize("mass", [-1.0, float("nan"), float("inf")])
def test_with_payload_rejects_bad_mass(tmp_path, mass):
    robot = mmac.load_robot(write(tmp_path, arm()))
    with pytest.raises(mmac.URDFError) as info:
        robot.with_payload(mass)
    assert info.value.link == "link2"  # the default payload link: the last one


def test_with_zero_payload_is_an_unchanged_copy(tmp_path):
    robot = mmac.load_robot(write(tmp_path, arm()))
    np.testing.assert_array_equal(robot.with_payload(0.0).dynamic_parameters(), robot.dynamic_parameters())


def test_with_payload_unknown_link(tmp_path):
    robot = mmac.load_robot(write(tmp_path, arm()))
    with pytest.raises(mmac.URDFError) as info:
        robot.with_payload(1.0, link="tool")  # merged into link2, not a moving body of its own
    assert info.value.link == "tool" and "link1" in str(info.value)


# ------------------------------------------------------------------ issue 6: every case named
@pytest.mark.parametrize(
    ("label", "mutate", "where", "words"),
    [
        ("non-numeric mass", lambda t: arm(link1=inertial(mass="abc")), {"link": "link1"}, ("mass", "'abc'")),
        ("empty mass", lambda t: arm(link2=inertial(mass="")), {"link": "link2"}, ("mass", "expected a number")),
        ("missing mass", lambda t: arm(link1=GOOD_INERTIAL.replace('<mass value="1.0"/>', "")), {"link": "link1"}, ("<mass",)),
        ("missing inertia", lambda t: arm(link2=inertial().split("<inertia ")[0] + "</inertial>"), {"link": "link2"}, ("<inertia>",)),
        ("missing ixy", lambda t: arm(link1=inertial().replace('ixy="0" ', "")), {"link": "link1"}, ("ixy",)),
        ("non-numeric inertia", lambda t: arm(link2=inertial(izz="big")), {"link": "link2"}, ("izz", "'big'")),
        ("two inertials", lambda t: arm(link1=GOOD_INERTIAL + GOOD_INERTIAL), {"link": "link1"}, ("<inertial>",)),
        ("non-numeric axis", lambda t: arm(axis1="x y z"), {"joint": "shoulder"}, ("axis", "3 numbers", "'x y z'")),
        ("short axis", lambda t: arm(axis2="0 1"), {"joint": "elbow"}, ("axis", "3 numbers", "'0 1'")),
        # yourdfpy reads the default axis (1, 0, 0), Pinocchio a zero one (found by the fuzzer)
        ("axis without xyz", lambda t: t.replace('<axis xyz="0 1 0"/>', '<axis x0z="0 1 0"/>'), {"joint": "elbow"}, ("<axis>", "xyz")),
        ("short origin", lambda t: t.replace('xyz="0.3 0 0"', 'xyz="0.3 0"'), {"joint": "elbow"}, ("origin", "3 numbers")),
        ("non-numeric limit", lambda t: t.replace('lower="-3"', 'lower="-pi"', 1), {"joint": "shoulder"}, ("limit", "'-pi'")),
        ("limits lower > upper", lambda t: t.replace('lower="-3" upper="3"', 'lower="3" upper="-3"', 1), {"joint": "shoulder"},
         ("lower", "upper", "lower=3 > upper=-3")),
        ("revolute without limit", lambda t: t.replace('<limit lower="-3" upper="3" effort="10" velocity="5"/>', "", 1),
         {"joint": "shoulder"}, ("limit",)),
        ("joint without type", lambda t: t.replace('name="elbow" type="revolute"', 'name="elbow"'), {"joint": "elbow"}, ("type",)),
        ("misspelt joint type", lambda t: arm(type1="revolut"), {"joint": "shoulder"}, ("revolut", "did you mean 'revolute'")),
        ("spherical joint", lambda t: arm(type2="spherical"), {"joint": "elbow"}, ("spherical", "revolute, continuous")),
        ("joint without parent", lambda t: t.replace('<parent link="link1"/>', ""), {"joint": "elbow"}, ("<parent",)),
        ("joint without child", lambda t: t.replace('<child link="tool"/>', ""), {"joint": "tool_joint"}, ("<child",)),
        ("duplicate joint", lambda t: t.replace('name="tool_joint"', 'name="elbow"'), {"joint": "elbow"}, ("twice",)),
        ("duplicate link", lambda t: arm(extra=f'\n  <link name="link2">{GOOD_INERTIAL}\n  </link>'), {"link": "link2"}, ("twice",)),
        ("unnamed link", lambda t: t.replace('<link name="tool"/>', "<link/>"), {}, ("<link>", "no name")),
        ("two roots", lambda t: arm(extra=SECOND_TREE), {"link": "base2"}, ("second root", "'base'")),
        ("cycle", lambda t: t.replace('<parent link="base"/>', '<parent link="link2"/>'), {"link": "link1"}, ("cycle",)),
    ],
)
def test_named_urdf_errors(tmp_path, label, mutate, where, words):
    """Issue 6, case 2: each bad description is a URDFError naming the file, the element and the value."""
    path = write(tmp_path, mutate(arm()))
    err = expect_urdf_error(path, **where)
    message = str(err).replace(str(path), "<path>")
    for word in words:
        assert word in message, (label, message)


SECOND_TREE = f"""
  <link name="base2"/>
  <joint name="other" type="continuous">
    <parent link="base2"/>
    <child link="link3"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="link3">{GOOD_INERTIAL}
  </link>"""


def test_floating_base(tmp_path):
    """A floating joint between the world and the arm's base: a floating base, named."""
    text = arm().replace(
        '<link name="base"/>',
        '<link name="world"/>\n  <joint name="float" type="floating"><parent link="world"/><child link="base"/></joint>\n'
        '  <link name="base"/>',
    )
    err = expect_urdf_error(write(tmp_path, text), joint="float")
    assert "floating" in str(err) and "fixed-base" in str(err)


@pytest.mark.parametrize(
    ("label", "text", "words"),
    [
        ("empty file", "", ("empty",)),
        ("whitespace only", "  \n\n", ("XML",)),
        ("binary garbage", "\x00\x01\x02garbage", ("XML",)),
        ("not XML", "robot: {name: arm}\n", ("XML",)),
        ("an SDF file", '<?xml version="1.0"?><sdf version="1.6"><model name="m"/></sdf>', ("<sdf>", "not <robot>")),
        ("no link", '<?xml version="1.0"?><robot name="r"/>', ("no link",)),
        ("xacro", ('<?xml version="1.0"?><robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                   '<xacro:property name="l" value="1"/><link name="a"/></robot>'), ("xacro",)),
    ],
)
def test_not_a_urdf(tmp_path, label, text, words):
    path = write(tmp_path, text, name="file.urdf")
    message = str(expect_urdf_error(path)).replace(str(path), "<path>")
    for word in words:
        assert word in message, (label, message)


def test_robot_without_name_is_named_after_the_file(tmp_path):
    """ur_description's ur3.urdf has a nameless <robot>: the name names nothing in the
    dynamics, so the robot is named after the file's stem (urdfdom and yourdfpy refuse
    the file as it is: mmac hands them a named copy)."""
    path = write(tmp_path, arm().replace('<robot name="bad_arm">', "<robot>"), name="my_arm.urdf")
    robot = mmac.load_robot(path)
    assert robot.name == "my_arm" and robot.joint_names == ["shoulder", "elbow"]
    assert "my_arm" in repr(robot)


def unlimited(type2="revolute"):
    """The template arm whose elbow (of ``type2``) has <limit effort velocity> but no lower
    and upper: a joint without limits (centauro's wheels, quadruped's knees)."""
    return arm(type2=type2).replace('<limit lower="-3" upper="3" effort="10" velocity="5"/>\n  </joint>\n  <link name="link2">',
                                    '<limit effort="10" velocity="5"/>\n  </joint>\n  <link name="link2">')


@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
def test_joint_without_limits_loads(tmp_path, kind):
    """No lower and upper: the range is (−inf, inf), as for a continuous joint; q is
    sampled over one turn (revolute) or a generic ±1 m (prismatic) where any q will do."""
    text = unlimited(kind)
    assert text.count('<limit effort="10" velocity="5"/>') == 1
    robot = mmac.load_robot(write(tmp_path, text))
    assert robot.joints[0].lower == -3 and robot.joints[0].upper == 3
    assert robot.joints[1].lower == -np.inf and robot.joints[1].upper == np.inf
    q = np.array([robot.random_configuration(np.random.default_rng(k)) for k in range(200)])
    assert np.all(np.isfinite(q)) and np.abs(q[:, 1]).max() <= (np.pi if kind == "revolute" else 1.0)
    lo, hi = robot.sampling_bounds()
    assert lo[0] == -3 and hi[0] == 3 and -lo[1] == hi[1] == (np.pi if kind == "revolute" else 1.0)


def test_certificate_samples_a_joint_without_limits_over_one_turn(tmp_path):
    """Assumption 3.1's check samples q over the joint ranges: [−π, π] for a revolute
    joint without limits; a prismatic one has no range to sample, an error naming it."""
    robot = mmac.load_robot(write(tmp_path, unlimited("revolute")))
    par = mmac.parametrize(robot)
    w = 0.05 * np.abs(par.theta_D) + 1e-4
    cert = mmac.certify_inertia_box(par, par.theta_D - w, par.theta_D + w, samples=50)
    assert np.isfinite(cert.min_eigenvalue) and abs(cert.q_worst[1]) <= np.pi
    prismatic = mmac.load_robot(write(tmp_path, unlimited("prismatic"), "p.urdf"))
    par = mmac.parametrize(prismatic)
    w = 0.05 * np.abs(par.theta_D) + 1e-4
    with pytest.raises(mmac.URDFError) as info:
        mmac.certify_inertia_box(par, par.theta_D - w, par.theta_D + w, samples=50)
    assert info.value.joint == "elbow" and "no limits" in str(info.value) and "check-bounds" in str(info.value)


def test_joint_limits_given_on_one_side_only(tmp_path):
    """lower without upper: the URDF format would read upper = 0; ambiguous, refused."""
    text = arm().replace('<limit lower="-3" upper="3"', '<limit lower="-3"', 1)
    err = expect_urdf_error(write(tmp_path, text), joint="shoulder")
    assert "lower only" in str(err)


def test_directory_is_not_a_urdf(tmp_path):
    err = expect_urdf_error(tmp_path)
    assert "directory" in str(err)


@pytest.mark.parametrize("source", [None, 3, 2.5, ["panda"], b"panda"])
def test_source_of_the_wrong_type(source):
    with pytest.raises(mmac.ConfigurationError, match="source: expected a URDF path or a robot name"):
        mmac.load_robot(source)


@pytest.mark.parametrize(("typo", "meant"), [("pandaa", "panda"), ("ur_5", "ur5"), ("PANDA", "panda"), ("thesis2link", "thesis_2link")])
def test_unknown_robot_name_suggests_the_nearest(typo, meant):
    with pytest.raises(mmac.UnknownRobotError) as info:
        mmac.load_robot(typo)
    msg = str(info.value)
    assert f"did you mean '{meant}'" in msg, msg
    assert ", ".join(mmac.available_robots()) in msg  # every valid name, listed


def test_unknown_locked_joint_suggests_the_nearest(tmp_path):
    err = expect_urdf_error(write(tmp_path, arm()), joint="elbo", locked_joints=("elbo",))
    assert "did you mean 'elbow'" in str(err)


def test_locked_joints_given_as_one_string(tmp_path):
    with pytest.raises(mmac.ConfigurationError, match="locked_joints"):
        mmac.load_robot(write(tmp_path, arm()), locked_joints="elbow")

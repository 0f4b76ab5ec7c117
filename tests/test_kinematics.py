"""Forward kinematics of the Poppy Torso (poppy-torso's URDF) and the motor-angle mapping."""

import numpy as np
import pytest

from poppy_coach.robot.kinematics import (JOINT_MAP, UrdfError, poppy_torso_urdf, read_urdf,
                                          urdf_angles)
from poppy_coach.robot.moves import Move, load_move
from poppy_coach.robot.parts import LEFT_ARM, RIGHT_ARM, TRUNK

TREE = read_urdf(poppy_torso_urdf())
ARM_LINKS = {s: (f"{s}_shoulder", f"{s}_shoulder_motor", f"{s}_upper_arm", f"{s}_forearm")
             for s in "lr"}


def frames(**degrees):
    """Link frames at one pose given in URDF joint degrees."""
    return {k: v[0] for k, v in TREE.link_frames(
        {j: np.radians([a]) for j, a in degrees.items()}).items()}


def position(f, link):
    return f[link][:3, 3]


def test_the_urdf_tree_has_the_torso_joints_parents_first():
    assert TREE.root == "base"
    assert set(TREE.moving_joints) == set(JOINT_MAP)
    seen = {TREE.root}
    for joint in TREE.joints:
        assert joint.parent in seen
        seen.add(joint.child)


def test_zero_pose_is_the_cad_pose_arms_out_to_the_sides():
    f = frames()
    for side, x in (("l", 1.0), ("r", -1.0)):
        shoulder, elbow = position(f, f"{side}_shoulder"), position(f, f"{side}_forearm")
        arm = elbow - shoulder
        assert arm[0] * x > 0.15 and abs(arm[1]) < 0.01 and abs(arm[2]) < 0.02
    # the trunk is upright: chest straight above the base, neck above the chest
    assert np.allclose(position(f, "chest")[:2], 0, atol=0.01)
    assert position(f, "neck")[2] > position(f, "chest")[2] > position(f, "spine")[2] > 0


def test_one_joint_turned_90_degrees_moves_only_its_links():
    zero = frames()
    bent = frames(l_elbow_y=-90)
    # the elbow stays where it is, the forearm turns from along x (out) to z (up)
    assert np.allclose(position(bent, "l_forearm"), position(zero, "l_forearm"))
    assert np.allclose(zero["l_forearm"][:3, 1], [1, 0, 0], atol=0.02)
    assert np.allclose(bent["l_forearm"][:3, 1], [0, 0, 1], atol=0.02)
    for link in TREE.links:
        if link != "l_forearm":
            assert np.allclose(bent[link], zero[link]), link


def test_abs_z_turns_everything_above_it_about_the_vertical():
    zero, turned = frames(), frames(abs_z=90)
    axis = position(zero, "spine")  # abs_z's axis is the vertical through the spine link
    quarter = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])  # +90 degrees about z
    for link in TREE.links:
        p0, p1 = position(zero, link) - axis, position(turned, link) - axis
        if link in ("base", "spine"):
            assert np.allclose(p0, p1)
        else:
            assert np.allclose(quarter @ p0, p1, atol=1e-3), link
    # the left shoulder goes from the robot's left (+x) to its back (+y): it turned left
    assert position(turned, "l_shoulder")[1] > 0.07


def test_the_same_as_ikpy_on_random_poses():
    """ikpy (installed with pypot) reads the same URDF its own way: same hand position."""
    ikpy_chain = pytest.importorskip("ikpy.chain")
    from ikpy.urdf.URDF import get_chain_from_joints

    names = ["abs_z", "bust_y", "bust_x", "r_shoulder_y", "r_shoulder_x", "r_arm_z", "r_elbow_y"]
    path = str(poppy_torso_urdf())
    chain = ikpy_chain.Chain.from_urdf_file(
        path, base_elements=get_chain_from_joints(path, names), last_link_vector=[0, 0.18, 0],
        active_links_mask=[False] + [True] * 7 + [False])
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.2, 1.2, (20, 7))
    f = TREE.link_frames({n: q[:, k] for k, n in enumerate(names)})["r_forearm"]
    ours = f[:, :3, 3] + 0.18 * f[:, :3, 1]
    theirs = np.array([chain.forward_kinematics([0, *row, 0])[:3, 3] for row in q])
    assert np.abs(ours - theirs).max() < 1e-9


def arm_directions(motors, degrees):
    """(upper arm, forearm) unit directions of each side at motor angles (degrees)."""
    f = TREE.link_frames(urdf_angles(motors, np.atleast_2d(degrees)))
    out = {}
    for s in "lr":
        upper = f[f"{s}_forearm"][:, :3, 3] - f[f"{s}_shoulder_motor"][:, :3, 3]
        out[s] = (upper / np.linalg.norm(upper, axis=1)[:, None], f[f"{s}_forearm"][:, :3, 1])
    return out


@pytest.mark.parametrize("pose, left, right", [
    # motor angles (the left arm's; the right's mirrored) -> (upper arm, forearm) directions
    # in the URDF frame: x the robot's left, -y its front, z up
    ({}, ([0, 0, -1], [0, -1, 0]), None),  # poppy-torso's zero: forearm forward
    ({"elbow_y": 90}, ([0, 0, -1], [0, 0, -1]), None),  # arm hanging straight
    ({"shoulder_y": -90, "elbow_y": 90}, ([0, -1, 0], [0, -1, 0]), None),  # arm forward
    ({"shoulder_x": 90, "elbow_y": 90}, ([1, 0, 0], [1, 0, 0]),
     ([-1, 0, 0], [-1, 0, 0])),  # out to the side
    ({"shoulder_y": -90}, ([0, -1, 0], [0, 0, 1]), None),  # forearm up
])
def test_motor_angles_give_the_poses_they_mean(pose, left, right):
    motors = LEFT_ARM + RIGHT_ARM
    flipped = {"shoulder_x", "arm_z"}  # mirror signs of parts.mirror_sign
    degrees = [pose.get(m[2:], 0.0) * (-1 if m[0] == "r" and m[2:] in flipped else 1)
               for m in motors]
    got = arm_directions(motors, degrees)
    right = right or left
    for side, expected in (("l", left), ("r", right)):
        for axis, want in zip(got[side], expected):
            assert axis[0] @ np.array(want, float) > 0.97, (side, axis[0], want)


def test_trunk_angles_turn_and_lean_the_way_they_mean():
    motors = TRUNK
    f = TREE.link_frames(urdf_angles(motors, [[30, 0, 0], [0, 20, 0], [0, 0, 20]]))
    neck = f["neck"][:, :3, 3]
    left_shoulder = f["l_shoulder"][:, :3, 3]
    assert left_shoulder[0, 1] > 0.03  # abs_z > 0: turned left (left shoulder goes back)
    assert neck[1, 1] < -0.02  # bust_y > 0: leaning forward (-y)
    assert neck[2, 0] < -0.02  # bust_x > 0: leaning to the robot's right (-x)


def test_the_shipped_moves_show_their_exercise():
    """In poppy-torso's angles, as imported: CTK's forearms up in front of the face (upper
    arms forward), at the end of RTK's first move the arms straight out to the sides."""
    inspire, spread = load_move("cacheTeteInspi"), load_move("ecarteBras")
    ctk = arm_directions(inspire.motors, inspire.positions[0])
    rtk = arm_directions(spread.motors, spread.positions[-1])
    for s, out in (("l", 1.0), ("r", -1.0)):
        (upper,), (fore,) = ctk[s]
        assert upper[1] < -0.9 and fore[2] > 0.9, (s, upper, fore)
        (upper,), (fore,) = rtk[s]
        assert upper[0] * out > 0.98 and upper @ fore > 0.99, (s, upper, fore)


def test_a_mirrored_move_gives_the_mirrored_body():
    """Every KERAAL move and its mirror (parts.mirror_sign, as the robot plays --mirror):
    the arm points and the chest reflect across the sagittal plane (x -> -x), within 1 cm:
    the URDF itself is 1 degree off symmetric (abs_z's origin has a yaw of 0.018 rad)."""
    for name in ("etirementLatGT", "cacheTeteInspi", "rotationTroncG", "ecarteBras"):
        move = load_move(name)
        mirrored = move.mirrored()
        a = TREE.link_frames(urdf_angles(move.motors, move.positions))
        b = TREE.link_frames(urdf_angles(mirrored.motors, mirrored.positions))
        reflect = np.array([-1.0, 1.0, 1.0])
        for s, o in (("l", "r"), ("r", "l")):
            for link in ARM_LINKS[s][1:]:
                assert np.abs(a[f"{s}{link[1:]}"][:, :3, 3] * reflect
                              - b[f"{o}{link[1:]}"][:, :3, 3]).max() < 0.01, (name, link)
        assert np.abs(a["neck"][:, :3, 3] * reflect - b["neck"][:, :3, 3]).max() < 0.01


def test_wrist_motors_are_ignored_and_missing_motors_rest():
    move = Move(np.array([0.0, 1.0]), ("l_wrist_y", "l_elbow_y"), np.array([[0, 90], [90, 0]]))
    angles = urdf_angles(move.motors, move.positions)
    assert "l_wrist_y" not in angles
    assert np.allclose(angles["l_elbow_y"], np.radians([0, -90]))  # straight, then bent
    assert np.allclose(angles["l_shoulder_y"], np.radians(90))  # motor 0 -> URDF +90


def test_bad_urdf_files_are_named(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link name='a'/><joint name='j' type='revolute'>"
                   "<parent link='a'/><child link='b'/></joint></robot>")
    with pytest.raises(UrdfError, match=r"bad.urdf: joint 'j': parent and child"):
        read_urdf(bad)
    bad.write_text("<robot><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
                   "<parent link='a'/><child link='b'/><origin xyz='0 zero 0'/></joint></robot>")
    with pytest.raises(UrdfError, match=r"joint 'j': xyz must be 3 numbers"):
        read_urdf(bad)
    bad.write_text("not xml")
    with pytest.raises(UrdfError, match="not XML"):
        read_urdf(bad)
    with pytest.raises(UrdfError, match="no such file"):
        read_urdf(tmp_path / "missing.urdf")

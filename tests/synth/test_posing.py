"""Tests of skeleton forward kinematics and linear blend skinning of the template."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softact.synth.hand import load_hand
from softact.synth.posing import pose_hand
from softact.synth.skeleton import JOINT_PARENTS, rot_x, rot_z

MESHES = Path(__file__).resolve().parents[2] / "meshes"


@pytest.fixture(scope="module")
def hand():
    """The shipped small hand."""
    return load_hand(MESHES / "hand_small.npz")


def test_rest_pose_reproduces_template(hand):
    """Zero angles and identity wrist give back the rest vertices and joints."""
    joints, verts = pose_hand(hand, np.zeros((5, 4)))
    assert np.allclose(joints, hand.joints, atol=1e-12)
    assert np.allclose(verts, hand.vertices, atol=1e-12)


def test_bone_lengths_are_preserved(hand, rng):
    """Random poses keep every bone length; batch shapes broadcast."""
    angles = rng.uniform(-0.3, 1.2, size=(7, 5, 4))
    joints, verts = pose_hand(hand, angles)
    assert joints.shape == (7, 21, 3) and verts.shape == (7, hand.num_vertices, 3)
    rest = np.linalg.norm(hand.joints[1:] - hand.joints[JOINT_PARENTS[1:]], axis=1)
    posed = np.linalg.norm(joints[:, 1:] - joints[:, JOINT_PARENTS[1:]], axis=2)
    assert np.allclose(posed, rest[None], atol=1e-12)


def test_wrist_transform_is_rigid(hand, rng):
    """A wrist rotation/translation moves joints and vertices rigidly."""
    angles = rng.uniform(0.0, 0.8, size=(5, 4))
    rot = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    t = rng.normal(size=3)
    j0, v0 = pose_hand(hand, angles)
    j1, v1 = pose_hand(hand, angles, rot, t)
    assert np.allclose(j1, j0 @ rot.T + t, atol=1e-12)
    assert np.allclose(v1, v0 @ rot.T + t, atol=1e-12)


def test_flexion_curls_toward_the_palm(hand):
    """Positive index flexion moves the index tip toward −z (palm side) and keeps other fingers still."""
    angles = np.zeros((5, 4))
    angles[1, 1:] = 0.5
    joints, verts = pose_hand(hand, angles)
    assert joints[8, 2] < hand.joints[8, 2] - 0.03
    others = np.isin(np.arange(21), [6, 7, 8], invert=True)
    assert np.allclose(joints[others], hand.joints[others])
    far = hand.vertex_finger == 3  # ring-finger vertices are not skinned to the index
    assert np.allclose(verts[far], hand.vertices[far], atol=1e-12)


def test_single_joint_flexion_matches_rotation(hand):
    """Flexing the middle PIP rotates the distal joints about the PIP's lateral axis by that angle."""
    angle = 0.7
    angles = np.zeros((5, 4))
    angles[2, 2] = angle
    joints, _ = pose_hand(hand, angles)
    frame = hand.joint_frames[10]
    expected = hand.joints[10] + (frame @ rot_x(-angle) @ frame.T) @ (hand.joints[12] - hand.joints[10])
    assert np.allclose(joints[12], expected, atol=1e-12)


def test_elementary_rotations_are_right_handed():
    """rot_x / rot_z turn the next axis toward the one after it by +angle (right-handed), matching the explicit matrices."""
    a = 0.3
    c, s = np.cos(a), np.sin(a)
    np.testing.assert_allclose(rot_z(a), [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], atol=1e-15)
    np.testing.assert_allclose(rot_x(a), [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]], atol=1e-15)
    np.testing.assert_allclose(rot_z(a) @ [1.0, 0.0, 0.0], [c, s, 0.0], atol=1e-15)  # x turns toward +y
    np.testing.assert_allclose(rot_x(a) @ [0.0, 1.0, 0.0], [0.0, c, s], atol=1e-15)  # y turns toward +z
    batch = rot_z(np.array([a, -a]))
    assert batch.shape == (2, 3, 3)
    np.testing.assert_allclose(batch[1] @ [1.0, 0.0, 0.0], [c, -s, 0.0], atol=1e-15)


def test_skinned_vertices_follow_their_bone(hand, rng):
    """Vertices owned fully by one segment move rigidly with that segment's frame."""
    angles = rng.uniform(0.0, 1.0, size=(5, 4))
    joints, verts = pose_hand(hand, angles)
    from softact.synth.skeleton import forward_kinematics

    _, frames = forward_kinematics(hand.skeleton, angles)
    for j in (7, 11):  # distal segments of index and middle
        rigid = np.flatnonzero(hand.skin_weights[:, j] > 0.999)
        assert rigid.size > 0
        local = (hand.vertices[rigid] - hand.joints[j]) @ hand.joint_frames[j]
        assert np.allclose(verts[rigid], joints[j] + local @ frames[j].T, atol=1e-9)


def test_bad_angle_shape_errors(hand):
    """Angles of the wrong shape raise a ValueError naming the expected shape."""
    with pytest.raises(ValueError, match=r"\(\.\.\., 5, 4\)"):
        pose_hand(hand, np.zeros((5, 3)))

"""The hand's URDF: valid (check_urdf), up to date, loads in PyBullet, physical numbers."""

import math
import os
import subprocess

import pybullet as pb
import pytest

from amph_sim import hand_model
from amph_sim.world import hand_urdf_path

REPO_URDF = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'urdf', 'amph_hand.urdf')


def test_check_urdf_accepts_it():
    result = subprocess.run(['check_urdf', REPO_URDF], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr
    assert 'root Link: palm has 6 child(ren)' in result.stdout


def test_committed_urdf_matches_generator():
    with open(REPO_URDF, encoding='utf-8') as f:
        assert f.read() == hand_model.generate_urdf()
    assert os.path.samefile(hand_urdf_path(), REPO_URDF)


def test_loads_in_pybullet_with_physical_links():
    client = pb.connect(pb.DIRECT)
    try:
        hand = pb.loadURDF(REPO_URDF, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                           physicsClientId=client)
        joints = {}
        total = pb.getDynamicsInfo(hand, -1, physicsClientId=client)[0]
        for i in range(pb.getNumJoints(hand, physicsClientId=client)):
            info = pb.getJointInfo(hand, i, physicsClientId=client)
            joints[info[1].decode()] = info
            total += pb.getDynamicsInfo(hand, i, physicsClientId=client)[0]
    finally:
        pb.disconnect(client)
    revolute = {n for n, i in joints.items() if i[2] == pb.JOINT_REVOLUTE}
    assert revolute == set(hand_model.ALL_JOINTS) and len(revolute) == 15
    assert joints['palm_camera_joint'][2] == pb.JOINT_FIXED
    assert 0.35 < total < 0.6            # a prosthetic hand: palm with motors + fingers
    # Anatomical limits (rad): MCP 90, PIP 110, DIP 80 degrees; thumb MCP 60, IP 80.
    assert joints['index_mcp'][9] == pytest.approx(1.5708, abs=1e-3)
    assert joints['middle_pip'][9] == pytest.approx(1.9199, abs=1e-3)
    assert joints['little_dip'][9] == pytest.approx(1.3963, abs=1e-3)
    assert joints['thumb_mcp'][9] == pytest.approx(1.0472, abs=1e-3)
    assert all(joints[n][8] == 0.0 for n in revolute)


def test_proportions_follow_buchholz():
    # Middle finger phalanges: 0.266, 0.170, 0.108 of a 0.19 m hand.
    lengths = hand_model.finger_lengths('middle')
    assert lengths[1:] == pytest.approx((0.0505, 0.0323, 0.0205), abs=2e-4)
    assert sum(lengths) == pytest.approx(0.19, abs=0.005)     # wrist crease to fingertip


def test_a_fingertip_adds_its_rounded_ends_mass():
    radius, length = 0.008, hand_model.finger_lengths('little')[3]
    mass, ixx, _, izz = hand_model.cylinder_inertia(radius, length)
    total, com, jxx, jyy, jzz = hand_model._with_tip(mass, length, ixx, izz, radius)
    cap = hand_model.DENSITY * 2 / 3 * math.pi * radius ** 3        # a hemisphere
    assert total == pytest.approx(mass + cap)
    assert length / 2 < com[2] < length and com[:2] == (0.0, 0.0)
    assert jxx == jyy and jzz > izz
    # About the DIP joint (the link's origin) the distal phalanx's inertia about doubles.
    before = ixx + mass * (length / 2) ** 2
    after = jxx + total * com[2] ** 2
    assert 1.8 < after / before < 2.6
    # Only tips get it, and the committed URDF has it (hand_model.TIP_MASS).
    assert hand_model.TIP_MASS
    assert '0.00574798' in hand_model.generate_urdf(tip_mass=False)
    assert '0.00574798' not in hand_model.generate_urdf()

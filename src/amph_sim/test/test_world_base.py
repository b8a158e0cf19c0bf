"""The hand's base (floating or on its mount), the little finger's stability, the floor."""

import subprocess

import numpy as np
import pybullet as pb
import pytest

from amph_control.postures import load_postures, MOTOR_NAMES

from amph_sim import hand_model, trial
from amph_sim.world import HAND_ORIENTATION, HAND_POSITION, World


def _lift_path(world, height=0.04, seconds=0.25):
    """Lift the hand `height` in `seconds` (trial.lift_hand); return the palm's positions."""
    path = []
    step = world.step

    def record(n=1):
        for _ in range(n):
            step(1)
            path.append(world.palm_pose()[0])
    world.step = record
    try:
        trial.lift_hand(world, np.array(world.hand_position), height, seconds)
        record(24)
    finally:
        world.step = step
    return np.array(path)


def test_the_mounted_hand_moves_as_the_floating_one():
    paths = {}
    for base in ('floating', 'mount'):
        w = World(base=base)
        try:
            start_pose = w.palm_pose()
            paths[base] = _lift_path(w)
            end_orn = w.palm_pose()[1]
        finally:
            w.close()
        # It only translates: the floating base's constraint lets it tilt 9e-5 rad (0.005
        # deg) in the lift without split impulse (2e-5 with), the mount not at all.
        assert np.allclose(end_orn, start_pose[1], atol=1e-4)
        paths[base + '_start'] = np.array(start_pose[0])
    # Same home pose (the palm's centre of mass at HAND_POSITION), the same lag behind the
    # targets (the slides' gain is the constraint's error reduction).
    assert np.allclose(paths['mount_start'], paths['floating_start'], atol=1e-6)
    assert paths['mount'][-1][2] - paths['mount_start'][2] == pytest.approx(0.04, abs=2e-4)
    assert np.abs(paths['mount'] - paths['floating']).max() < 3e-4


def test_the_mount_refuses_to_turn_the_hand():
    w = World(base='mount')
    try:
        assert w.base_constraint is None and len(w._slides) == 3
        with pytest.raises(ValueError, match='only translates'):
            w.move_hand(HAND_POSITION, orientation=(0.0, 0.0, 0.0, 1.0))
        w.move_hand(HAND_POSITION, orientation=HAND_ORIENTATION)
    finally:
        w.close()
    with pytest.raises(ValueError, match='mount'):
        World(base='wall')


def test_the_mounted_urdf_is_valid(tmp_path):
    rot = np.array(pb.getMatrixFromQuaternion(HAND_ORIENTATION)).reshape(3, 3)
    text = hand_model.mount_urdf(hand_model.generate_urdf(),
                                 pb.getEulerFromQuaternion(HAND_ORIENTATION), rot.T[:, 2])
    path = tmp_path / 'mounted.urdf'
    path.write_text(text)
    result = subprocess.run(['check_urdf', str(path)], capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr
    assert 'root Link: mount has 1 child(ren)' in result.stdout


def _close_on_nothing(world, seconds=2.0):
    world.set_setpoints(dict(zip(MOTOR_NAMES, load_postures()['cylindrical'].targets)))
    world.step(int(seconds / world.timestep))
    return world.read_joints()


@pytest.mark.parametrize('options', [{}, dict(inertia_scale={'little': 2.0})],
                         ids=['default', 'little_inertia_2x'])
def test_the_little_finger_closes_within_its_limits_as_the_ring_does(options):
    w = World(**options)
    try:
        angles = _close_on_nothing(w)
        for name in hand_model.finger_joint_names('little'):
            info = pb.getJointInfo(w.hand, w.joint_index[name], physicsClientId=w.client)
            assert info[8] - 0.03 < angles[name] < info[9] + 0.03, name
        # Closed, as the ring finger on the same cord travel (it ended 0.5 rad hyperextended
        # before the tips had mass and split impulse was off). Its cord's moment arms are
        # 0.84x the index's, the ring's 0.95x (tendon.ARM_SCALE): at the same motor angle its
        # PIP flexes 0.13 rad less than the ring's (1.42 vs 1.56).
        for joint in ('mcp', 'pip', 'dip'):
            assert angles[f'little_{joint}'] == pytest.approx(angles[f'ring_{joint}'], abs=0.16)
    finally:
        w.close()


@pytest.mark.parametrize('lean', [False, True])
def test_the_floor_catches_a_dropped_object(lean):
    w = World(lean_broadphase=lean)
    try:
        w.place_object('062_dice')
        w.drop_stand()
        w.step(480)
        lo, hi = w._object_meta['bounds']
        height = w.object_position()[2]
        assert 0.0 < height < max(hi[i] - lo[i] for i in range(3))   # resting on z = 0
    finally:
        w.close()


def test_the_lean_broadphase_keeps_the_hands_contacts_with_object_and_stand():
    w = World(lean_broadphase=True)
    try:
        c = w.client
        # The apple's spherical grasp touches the stand with either broadphase (the mug's
        # cylindrical did before the fingertips had mass; now only with the default one).
        w.place_object('013_apple', randomize=True, seed=0)
        w.set_setpoints(dict(zip(MOTOR_NAMES, load_postures()['spherical'].targets)))
        touched = set()
        for _ in range(600):
            w.step(4)
            touched |= {p[2] for p in pb.getContactPoints(w.hand, physicsClientId=c)}
        assert w.object in touched and w.stand in touched
    finally:
        w.close()


def test_the_stand_takes_a_width_and_refuses_nonsense():
    w = World(collision=False)
    try:
        w.load_object('062_dice')
        own = w.stand_width
        w.set_stand_width(0.05)
        lo, hi = pb.getAABB(w.stand, physicsClientId=w.client)
        assert abs((hi[0] - lo[0]) - 0.05) < 0.003       # AABB margin aside
        for bad in (float('nan'), 0.0, -0.01, 1.0):
            with pytest.raises(ValueError, match='stand width'):
                w.set_stand_width(bad)
        assert w.stand_width == 0.05 and own != 0.05
    finally:
        w.close()

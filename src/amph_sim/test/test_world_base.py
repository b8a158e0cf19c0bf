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


@pytest.mark.parametrize('base', ['fixed', 'split'])
def test_the_hand_fixed_in_its_frame_moves_as_the_floating_one(base):
    paths = {}
    for name in ('floating', base):
        w = World(base=name)
        try:
            paths[name + '_start'] = np.array(w.palm_pose()[0])
            paths[name] = _lift_path(w)
            if name == base:
                with pytest.raises(ValueError, match='only translates'):
                    w.move_hand(HAND_POSITION, orientation=(0.0, 0.0, 0.0, 1.0))
                # pybullet's palm has not moved: the world did, by frame_offset.
                assert np.allclose(np.array(w.palm_pose()[0]) - w.frame_offset,
                                   paths[name + '_start'], atol=1e-9)
        finally:
            w.close()
    assert np.allclose(paths[base + '_start'], paths['floating_start'], atol=1e-6)
    assert paths[base][-1][2] - paths[base + '_start'][2] == pytest.approx(0.04, abs=2e-4)
    assert np.abs(paths[base] - paths['floating']).max() < 3e-4


@pytest.mark.parametrize('base', ['fixed', 'split'])
def test_a_falling_object_falls_as_in_the_world_while_the_hand_moves(base):
    # The hand's frame accelerates; the object must not feel it: its world path is the
    # free fall's whatever the hand does (the gravity has the frame's acceleration off).
    w = World(base=base)
    try:
        w.place_object('062_dice')
        w.drop_stand()
        # Bullet's velocity damping (0.04, on the velocity in the simulation's frame: here
        # the hand's) aside, which moves this fall by 0.1 mm across and 2.7 mm down.
        pb.changeDynamics(w.object, -1, linearDamping=0.0, angularDamping=0.0,
                          physicsClientId=w.client)
        start = np.array(w.object_position())
        path = [start]
        shake = np.array(HAND_POSITION)
        for i in range(1, 61):
            w.move_hand(shake + (0.02 * np.sin(i / 5.0), 0.01 * i / 60, 0.03 * i / 60))
            w.step()
            path.append(np.array(w.object_position()))
        assert np.linalg.norm(np.array(w.frame_offset)) > 0.02
        path = np.array(path)
        assert np.abs(path[:, :2] - start[:2]).max() < 1e-6
        # pybullet's semi-implicit Euler: z_k = z_0 - g dt^2 k (k + 1) / 2.
        k = np.arange(len(path))
        fall = 9.81 * w.timestep ** 2 * k * (k + 1) / 2
        assert np.abs(path[:, 2] - (start[2] - fall)).max() < 1e-6
    finally:
        w.close()


def test_an_object_left_on_its_stand_stays_there_when_the_hand_lifts():
    # The stand moves by teleport on the split base (it stands where it is in the world
    # less the hand's travel): the box must stay on it as it does for the floating hand
    # (which the box settles against by 0.5 mm either way), and come back after a reset.
    ends = {}
    for base in ('floating', 'split'):
        w = World(base=base)
        try:
            w.place_object('009_gelatin_box')
            w.step(24)
            start = np.array(w.object_position())
            trial.lift_hand(w, np.array(w.hand_position), 0.05, 0.5)
            w.step(48)
            ends[base] = np.array(w.object_position())
            assert np.linalg.norm(ends[base] - start) < 1e-3, base
            assert w.palm_pose()[0][2] - HAND_POSITION[2] == pytest.approx(0.05, abs=1e-3)
            w.reset_hand()
            assert w.frame_offset == (0.0, 0.0, 0.0)
            assert np.linalg.norm(np.array(w.object_position()) - start) < 1e-3, base
        finally:
            w.close()
    assert np.linalg.norm(ends['split'] - ends['floating']) < 2e-4


def test_the_split_hand_is_the_hand():
    # The same links where the one-body hand has them, the same joints; closing on nothing
    # (no contact: the fingers do not move one another with the palm fixed) ends alike.
    worlds = {base: World(base=base) for base in ('fixed', 'split')}
    try:
        fixed, split = worlds['fixed'], worlds['split']
        assert split.joint_names == fixed.joint_names
        assert len(split.hand_bodies) == 6 and len(fixed.hand_bodies) == 1

        def link_positions(w):
            return {name: np.array(pb.getLinkState(w.link_body[name], i,
                                                   computeForwardKinematics=True,
                                                   physicsClientId=w.client)[4])
                    for name, i in w.link_index.items() if i >= 0}
        at_rest = link_positions(fixed)
        assert set(link_positions(split)) >= set(at_rest)
        for name, position in link_positions(split).items():
            if name in at_rest:
                assert np.allclose(position, at_rest[name], atol=1e-9), name
        closed = {base: _close_on_nothing(w) for base, w in worlds.items()}
        assert min(closed['fixed'].values()) > -0.1 and max(closed['fixed'].values()) > 1.0
        for name, angle in closed['fixed'].items():
            assert closed['split'][name] == pytest.approx(angle, abs=0.01), name
    finally:
        for w in worlds.values():
            w.close()


def test_the_split_urdfs_are_valid(tmp_path):
    parts = hand_model.split_urdf(hand_model.generate_urdf())
    assert list(parts) == ['palm', 'index', 'middle', 'ring', 'little', 'thumb']
    for name, text in parts.items():
        path = tmp_path / f'{name}.urdf'
        path.write_text(text)
        result = subprocess.run(['check_urdf', str(path)], capture_output=True, text=True,
                                timeout=30)
        assert result.returncode == 0, result.stderr
        root = 'palm' if name == 'palm' else f'{name}_root'
        assert f'root Link: {root} has 1 child(ren)' in result.stdout, result.stdout


def test_with_the_hand_in_its_own_group_a_thumb_rotation_leaves_no_trace():
    # Bullet's pair cache keeps the hand's mutual pairs in an order that depends on what the
    # hand did; out of the cache (hand_group), an offer after a thumb rotation and a reset
    # is the same to the bit as in a fresh World.
    def offered(rotate):
        w = World(hand_group=True)
        try:
            if rotate:
                w.set_setpoints({'thumb_rotation': 1.0, 'index_flex': 3.0})
                w.step(480)
            trial.offer(w, '009_gelatin_box', 7)
            w.step(24)
            return w.read_joints(), tuple(trial._palm_relative(w))
        finally:
            w.close()
    assert offered(True) == offered(False)

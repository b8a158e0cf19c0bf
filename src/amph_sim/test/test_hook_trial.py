"""The hook trial: the pitcher's handle round the straight fingers, curled fingers hold it."""

import math

import numpy as np
import pybullet as pb

from amph_sim import trial

PITCHER = '019_pitcher_base'


def _mesh_to_palm(world, point):
    pos, orn = pb.getBasePositionAndOrientation(world.object, physicsClientId=world.client)
    rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
    origin = np.array(pos) - rot @ np.array(world._object_meta['com'])
    palm, palm_orn = world.palm_pose()
    palm_rot = np.array(pb.getMatrixFromQuaternion(palm_orn)).reshape(3, 3)
    return palm_rot.T @ (origin + rot @ np.array(point) - np.array(palm))


def _handle_point(radius, z):
    a = math.radians(trial._PITCHER_HANDLE_DEG)
    return (trial._PITCHER_AXIS[0] + radius * math.cos(a),
            trial._PITCHER_AXIS[1] + radius * math.sin(a), z)


def test_the_pitcher_collides_with_its_handle_open_to_a_finger(world):
    world.load_object(PITCHER)
    world.pose_object_at((0.0, 2.0, 0.5), 0.0, stand=False, anchor=(0.0, 0.0, 0.0))
    widths = []
    for z in (0.12, 0.14, 0.16, 0.18):
        mid = np.array(_handle_point(0.071, z)) + (0.0, 2.0, 0.5)
        out = np.array(_handle_point(0.11, z)) - np.array(_handle_point(0.071, z))
        hits = pb.rayTestBatch([tuple(mid)] * 2, [tuple(mid - out), tuple(mid + out)],
                               physicsClientId=world.client)
        assert all(h[0] == world.object for h in hits)      # body one side, bar the other
        widths.append(np.linalg.norm(np.array(hits[0][3]) - np.array(hits[1][3])))
    # The former four hulls (body, bar, junctions) left 1.4 cm; the index is 1.9 cm thick.
    assert min(widths) > 0.0205 and max(widths) < 0.027, widths


def test_the_hook_offer_puts_the_straight_fingers_through_the_handle(world):
    trial.offer(world, PITCHER, seed=3)
    bar = _mesh_to_palm(world, _handle_point(0.09, 0.15))
    body = _mesh_to_palm(world, (*trial._PITCHER_AXIS, 0.15))
    # Fingers: axis at palm x 0.004, 9.5 mm radius, MCP at z 0.088, PIP at 0.135.
    assert bar[0] > 0.0135 and body[0] < -0.0055 - 0.05
    assert 0.1 < bar[2] < 0.135
    assert max(abs(a) for a in world.read_joints().values()) < 0.1     # straight (6 deg)
    assert world.object_position()[2] > 0.25                            # on its stand


def test_a_hook_holds_the_pitcher_and_straight_fingers_do_not(world, tmp_path):
    from amph_control.postures import default_path, load_postures
    table = load_postures()
    assert table['hook'].targets[0] == 0.0 and table['hook'].targets[5] == 0.0
    result = trial.run_trial(world, PITCHER, 'hook', 0, table)
    assert result['held'] and result['height_m'] > 0.05, result
    thumb = [world.link_index[n] for n in ('thumb_metacarpal', 'thumb_proximal',
                                           'thumb_distal')]
    assert not [c for c in pb.getContactPoints(world.hand, world.object,
                                               physicsClientId=world.client)
                if c[3] in thumb]                           # the thumb stays out of the way
    lines = [('  hook: {targets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], speed: 8.0}'
              if line.strip().startswith('hook:') else line)
             for line in open(default_path()).read().splitlines()]
    straight = tmp_path / 'straight.yaml'
    straight.write_text('\n'.join(lines) + '\n')
    result = trial.run_trial(world, PITCHER, 'hook', 0, load_postures(str(straight)))
    # Hanging on straight fingers the pitcher swings round them (it is lifted, not held).
    assert not result['held'] and result['moved_m'] > 0.03, result


def test_the_live_simulator_path_offers_hooks_and_judges_the_hold(world):
    # /sim/place_object -> trial.offer, the controller's hook, /sim/check_hold.
    trial.offer(world, PITCHER, seed=5, randomize=True)
    trial.execute_grasp(world, 'hook')
    held, message = trial.check_hold(world)
    assert held, message
    trial.offer(world, PITCHER, seed=5, randomize=True)          # hand open: not held
    held, message = trial.check_hold(world)
    assert not held and message.startswith('dropped'), message


def test_other_objects_are_offered_as_before(world):
    spec = trial.offer(world, '025_mug', seed=1)
    assert spec.name == '025_mug' and '025_mug' not in trial.HANDLES
    expected_x = world.palm_to_world((0.015, 0.0, 0.0))[0]
    assert world.object_position()[0] > expected_x                  # in front of the palm

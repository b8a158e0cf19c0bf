"""grasp_trial: JSON report, a held grasp, an empty grasp dropped, bad input."""

import json

import pytest

from amph_sim import grasp_trial_cli


def run(capsys, *argv):
    code = grasp_trial_cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_mug_cylindrical_is_held_and_reported(capsys, tmp_path):
    snap = tmp_path / 'snap.png'
    code, out, _ = run(capsys, '--object', '025_mug', '--grasp', 'cylindrical', '--trials',
                       '2', '--snapshot', str(snap), '--json')
    assert code == 0
    report = json.loads(out)
    assert report['trials'] == 2 and len(report['results']) == 2
    assert report['held'] >= 1
    assert snap.stat().st_size > 1000


def test_open_hand_drops_the_object(capsys, tmp_path):
    # A posture table whose "cylindrical" is the open hand cannot hold anything.
    table = tmp_path / 'open.yaml'
    from amph_control.postures import default_path
    text = open(default_path()).read()
    lines = [('  cylindrical: {targets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], speed: 8.0}'
              if line.strip().startswith('cylindrical:') else line)
             for line in text.splitlines()]
    table.write_text('\n'.join(lines) + '\n')
    code, out, _ = run(capsys, '--object', '025_mug', '--grasp', 'cylindrical',
                       '--postures', str(table), '--json')
    assert code == 0
    report = json.loads(out)
    assert report['held'] == 0 and report['results'][0]['moved_m'] > 0.05


def test_the_split_hand_holds_the_mug_too(capsys):
    code, out, _ = run(capsys, '--object', '025_mug', '--grasp', 'cylindrical', '--base',
                       'split', '--json')
    report = json.loads(out)
    assert code == 0 and report['base'] == 'split' and report['held'] == 1
    assert report['results'][0]['height_m'] > 0.1        # it went up with the hand


def test_a_trial_is_its_seeds_whatever_ran_before(capsys):
    _, out, _ = run(capsys, '--object', '062_dice', '--grasp', 'pinch', '--seed', '4',
                    '--trials', '3', '--json')
    three = json.loads(out)['results']
    _, out, _ = run(capsys, '--object', '062_dice', '--grasp', 'pinch', '--seed', '6',
                    '--json')
    assert json.loads(out)['results'][0] == dict(three[2])
    assert [r['seed'] for r in three] == [4, 5, 6]


def test_bad_input_exits_2_with_one_line(capsys):
    for argv in (('--object', 'teapot', '--grasp', 'pinch'),
                 ('--object', '062_dice', '--grasp', 'fist'),
                 ('--object', '062_dice', '--grasp', 'pinch', '--trials', '0'),
                 ('--object', '062_dice', '--grasp', 'pinch', '--base', 'wall')):
        code, _, err = run(capsys, *argv)
        assert code == 2 and len(err.strip().splitlines()) == 1


def test_check_hold_tells_a_held_mug_from_an_open_hand():
    from amph_control.postures import load_postures, MOTOR_NAMES
    from amph_sim.trial import check_hold, ramp_to
    from amph_sim.world import World
    world = World()
    try:
        posture = load_postures()['cylindrical']
        world.reset_hand()
        ramp_to(world, dict(world.model.setpoints, thumb_rotation=posture.targets[-1]),
                posture.speed, settle_s=0.2)
        world.place_object('025_mug', randomize=True, seed=3)
        world.step(24)
        ramp_to(world, dict(zip(MOTOR_NAMES, posture.targets)), posture.speed)
        held, message = check_hold(world)
        assert held, message
        ramp_to(world, dict.fromkeys(MOTOR_NAMES, 0.0), 12.0)
        world.place_object('025_mug', randomize=True, seed=3)
        held, message = check_hold(world)
        assert not held and message.startswith('dropped'), message
    finally:
        world.close()


def test_a_trial_grasp_runs_the_hand_controller_thumb_first():
    from amph_control.hand_controller import HOLDING
    from amph_control.postures import load_postures
    from amph_sim.trial import execute_grasp
    from amph_sim.world import World
    world = World()
    seen = []
    set_setpoints = world.set_setpoints
    world.set_setpoints = lambda targets: (seen.append(dict(targets)), set_setpoints(targets))
    try:
        controller = execute_grasp(world, 'tripod')
        targets = load_postures()['tripod'].targets
        assert controller.state == HOLDING
        assert world.motor_states()[0][1] == pytest.approx(targets[1], abs=0.1)
        first_flex = next(k for k, s in enumerate(seen) if s['index_flex'] > 0.0)
        assert first_flex > 0
        # The fingers start only once the thumb rotation is measured near its target.
        assert seen[first_flex - 1]['thumb_rotation'] == targets[5]
    finally:
        world.close()


def test_collision_shapes_are_cheap(monkeypatch):
    import dataclasses

    import pybullet as pb
    import trimesh

    from amph_sim import objects
    from amph_sim.world import World
    folder = objects.prepare('013_apple', None)['folder']
    hull = trimesh.load_mesh(f'{folder}/hull-{objects.HULL_VERTICES}_0.obj')
    assert 20 < len(hull.vertices) <= objects.HULL_VERTICES     # the full hull has 4374
    monkeypatch.setitem(objects.OBJECTS, '009_gelatin_box', dataclasses.replace(
        objects.OBJECTS['009_gelatin_box'], box=True))
    world = World()
    try:
        kinds = {}
        for name in ('013_apple', '009_gelatin_box'):
            world.load_object(name)
            kinds[name] = [shape[2] for shape in pb.getCollisionShapeData(
                world.object, -1, physicsClientId=world.client)]
        assert kinds == {'013_apple': [pb.GEOM_MESH], '009_gelatin_box': [pb.GEOM_BOX]}
    finally:
        world.close()
    # The box variant wrote its own URDF; the default one (hull) is restored.
    monkeypatch.undo()
    assert 'box size' not in open(objects.prepare('009_gelatin_box', None)['urdf']).read()

"""grasp_trial: JSON report, a held grasp, an empty grasp dropped, bad input."""

import json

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


def test_bad_input_exits_2_with_one_line(capsys):
    for argv in (('--object', 'teapot', '--grasp', 'pinch'),
                 ('--object', '062_dice', '--grasp', 'fist'),
                 ('--object', '062_dice', '--grasp', 'pinch', '--trials', '0')):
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

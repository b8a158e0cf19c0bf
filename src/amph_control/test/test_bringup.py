"""The system plan, the bring-up supervisor and the launch file agree and behave."""

import importlib.util
import io
import json
import os
import sys
import time

import pytest

from amph_control import bringup
from amph_control.system_plan import NodeEntry, plan, PlanError

HERE = os.path.dirname(os.path.abspath(__file__))
LAUNCH_FILE = os.path.join(HERE, '..', 'launch', 'amph.launch.py')


def load_launch_module():
    spec = importlib.util.spec_from_file_location('amph_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sim_plan_has_simulator_and_no_hardware_nodes():
    names = [e.name for e in plan('sim')]
    assert 'simulator' in names
    assert 'motor_driver' not in names and 'camera_node' not in names
    for needed in ('classifier_node', 'example_collector', 'dataset_recorder', 'trainer_node',
                   'emg_source', 'gesture', 'speech', 'nlu', 'hand_controller'):
        assert needed in names
    assert 'gui' not in names
    assert 'gui' in [e.name for e in plan('sim', include_optional={'gui'})]


def test_real_plan_drives_the_hand_instead_of_the_simulator():
    names = [e.name for e in plan('real')]
    assert 'motor_driver' in names and 'camera_node' in names and 'simulator' not in names
    emg = next(e for e in plan('real') if e.name == 'emg_source')
    assert emg.parameters == {'source': 'myo'}
    emg_sim = next(e for e in plan('sim') if e.name == 'emg_source')
    assert emg_sim.parameters == {'use_sim_time': True, 'source': 'replay'}


def test_in_simulation_every_node_runs_on_the_simulators_clock():
    sim = plan('sim', include_optional={'gui'})
    for entry in sim:
        if entry.name == 'simulator':
            assert entry.parameters.get('publish_clock') is True
            assert 'use_sim_time' not in entry.parameters
        else:
            assert entry.parameters.get('use_sim_time') is True, entry.name
    for entry in plan('real', include_optional={'gui'}):
        assert 'use_sim_time' not in entry.parameters
        assert 'publish_clock' not in entry.parameters
    alone = plan('sim', only={'hand_controller', 'nlu'})     # no simulator: no /clock
    assert all('use_sim_time' not in e.parameters for e in alone)
    hand = plan('sim', only={'hand_controller', 'simulator'},
                overrides={'hand_controller': {'use_sim_time': False}})[1]
    assert hand.parameters == {'use_sim_time': False}
    assert '-p' in hand.ros_args() and 'use_sim_time:=false' in hand.ros_args()


def test_a_clock_that_is_not_a_node_of_its_mode_is_a_one_line_error(tmp_path):
    path = tmp_path / 'system.yaml'
    path.write_text('clock: {real: simulator}\nnodes:\n'
                    '  - {name: simulator, package: amph_sim, executable: simulator, '
                    'modes: [sim]}\n')
    with pytest.raises(PlanError, match="clock: real: 'simulator' is not a node"):
        plan('sim', path=str(path))
    path.write_text('clock: [simulator]\nnodes:\n'
                    '  - {name: simulator, package: amph_sim, executable: simulator}\n')
    with pytest.raises(PlanError, match='"clock" must map'):
        plan('sim', path=str(path))


def test_launch_file_starts_exactly_the_bringup_plan():
    launch = load_launch_module()
    for mode in ('sim', 'real'):
        for gui in (False, True):
            specs = launch.node_specs(mode, gui)
            entries = plan(mode, include_optional={'gui'} if gui else set())
            assert [(s[0], s[1], s[2]) for s in specs] == [
                (e.package, e.executable, e.name) for e in entries]


def test_bad_mode_node_and_override_are_one_line_errors():
    with pytest.raises(PlanError, match='unknown mode'):
        plan('moon')
    with pytest.raises(PlanError, match='unknown node'):
        plan('sim', only={'nosuchnode'})
    with pytest.raises(PlanError, match='node.parameter=value'):
        bringup.parse_overrides(['noequals'])
    assert bringup.parse_overrides(['simulator.gui=true', 'nlu.threshold=0.5']) == {
        'simulator': {'gui': True}, 'nlu': {'threshold': 0.5}}


def test_overrides_become_ros_arguments():
    entry = plan('sim', only={'simulator'}, overrides={'simulator': {'gui': True}})[0]
    args = entry.ros_args()
    assert args[:3] == ['--ros-args', '-r', '__node:=simulator']
    assert args[-2:] == ['-p', 'gui:=true']


def test_dry_run_json_lists_the_plan(capsys):
    assert bringup.main(['--dry-run', '--json', '--mode', 'real']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['mode'] == 'real'
    assert [n['name'] for n in data['nodes']] == [e.name for e in plan('real')]


def test_unknown_node_exits_2_with_one_line(capsys):
    assert bringup.main(['--only', 'nosuchnode']) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('bringup: unknown node') and '\n' not in err


def test_a_parameter_for_an_unknown_node_is_refused(capsys):
    with pytest.raises(PlanError, match='unknown node.*simulater'):
        plan('sim', overrides={'simulater': {'gui': True}})
    assert bringup.main(['--dry-run', '--param', 'simulater.gui=true']) == 2   # was 0
    err = capsys.readouterr().err.strip()
    assert err.startswith('bringup: unknown node(s) simulater') and '\n' not in err
    assert plan('sim', overrides={'motor_driver': {'pin_factory': 'mock'}})  # other mode


def _child(code):
    return [sys.executable, '-c', code]


def test_supervisor_prefixes_output_reports_deaths_and_stops_cleanly():
    forever = ('import signal, sys, time\n'
               'signal.signal(signal.SIGINT, lambda *a: (print("bye", flush=True), '
               'sys.exit(0)))\n'
               'print("up", flush=True)\n'
               'while True: time.sleep(0.05)\n')
    dies = 'print("crash", flush=True); raise SystemExit(7)'
    entries = [NodeEntry('keeper', 'p', 'e'), NodeEntry('dier', 'p', 'e')]
    scripts = {'keeper': forever, 'dier': dies}
    out = io.StringIO()
    sup = bringup.Supervisor(entries, out=out, argv_for=lambda e: _child(scripts[e.name]))
    sup.start_all()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and sup.exit_codes.get('dier') is None:
        sup.poll()
        time.sleep(0.05)
    assert sup.exit_codes['dier'] == 7
    assert sup.procs['keeper'].poll() is None, 'one node dying must not stop the others'
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and '[keeper] up' not in out.getvalue():
        time.sleep(0.05)
    codes = sup.stop_all(timeout=5)
    assert codes['keeper'] == 0, 'SIGINT must let the node shut down cleanly'
    text = out.getvalue()
    assert '[keeper] up' in text and '[dier] crash' in text
    assert 'dier exited with code 7' in text
    deadline = time.monotonic() + 2
    while time.monotonic() < deadline and '[keeper] bye' not in out.getvalue():
        time.sleep(0.05)
    assert '[keeper] bye' in out.getvalue()


def test_supervisor_respawns_when_asked():
    entries = [NodeEntry('flaky', 'p', 'e')]
    out = io.StringIO()
    sup = bringup.Supervisor(entries, respawn=True, out=out,
                             argv_for=lambda e: _child('raise SystemExit(3)'))
    sup.start_all()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and out.getvalue().count('started flaky') < 2:
        sup.poll()
        time.sleep(0.05)
    sup.stop_all(timeout=1)
    assert out.getvalue().count('started flaky') >= 2

"""Benchmark of the simulation: real-time factor, palm-camera fps, grasp success per pair.

    python bench/bench_sim.py [--trials 20] [--quick]

Prints a table and writes out/bench/bench_sim.json; PNGs of the hand holding each object go
to out/sim/grasp_<object>.png and a montage to out/sim/grasps.png. Baseline in the same
run: the same scene stepped by bare pybullet, without the tendon/motor model.
"""

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TOP = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(TOP, 'src', 'amph_sim'))

from benchlib import machine, write_json  # noqa: E402


def real_time_factor(seconds=10.0, hand_params=None, **world_options):
    """Return (RTF with tendons, RTF of plain pybullet on the same motion) for the mug grasp.

    Run 1: the tendon hand (motors, encoders, PIDs, cords, springs) closes the cylindrical
    grasp on the mug and holds it; the joint torques of every step are recorded. Run 2: a
    fresh, identical world replays those torques with nothing but pybullet calls (one
    setJointMotorControlArray and one stepSimulation per step): plain PyBullet on the same
    scene and the same motion, so the difference is the cost of our per-step Python.
    """
    import pybullet as pb

    from amph_control.postures import load_postures, MOTOR_NAMES
    from amph_sim.world import World
    steps = int(seconds * 240)
    recorded = []
    rates = []
    for replay in (False, True):
        world = World(hand_params=hand_params, **world_options)
        try:
            world.place_object('025_mug')
            world.step(10)
            world.set_setpoints(dict(zip(MOTOR_NAMES,
                                         load_postures()['cylindrical'].targets)))
            if not replay:
                model_step = world.model.step_lists

                def record(*args):
                    torques = model_step(*args)
                    recorded.append(torques)
                    return torques
                world.model.step_lists = record
                start = time.perf_counter()
                world.step(steps)
            else:
                hand, indices, c = world.hand, world._indices, world.client
                start = time.perf_counter()
                for torques in recorded:
                    pb.setJointMotorControlArray(hand, indices, pb.TORQUE_CONTROL,
                                                 forces=torques, physicsClientId=c)
                    pb.stepSimulation(physicsClientId=c)
            rates.append(steps * world.timestep / (time.perf_counter() - start))
        finally:
            world.close()
    return tuple(rates)


def camera_fps(sizes=((80, 60), (320, 240)), frames=60):
    """Return {"WxH": frames per second} of the palm camera with the apple in view."""
    from amph_sim.world import World
    world = World()
    out = {}
    try:
        world.place_object('013_apple')
        for width, height in sizes:
            world.render(width, height)
            start = time.perf_counter()
            for _ in range(frames):
                world.render(width, height)
            out[f'{width}x{height}'] = frames / (time.perf_counter() - start)
    finally:
        world.close()
    return out


def grasp_success(trials, out_dir):
    """Run `trials` trials of each paper pair; return rows and write the snapshots."""
    import cv2

    from amph_control.postures import load_postures
    from amph_sim.objects import OBJECTS
    from amph_sim.snapshot import external_view
    from amph_sim.trial import run_trial
    from amph_sim.world import World
    table = load_postures()
    world = World()
    rows = []
    try:
        for name, spec in OBJECTS.items():
            start = time.perf_counter()
            path = os.path.join(out_dir, f'grasp_{name}.png')
            results = []
            saved = False
            for seed in range(trials):
                # Picture the first trial that holds (else the last one).
                shot = {}
                keep = None if saved else (lambda w, s=shot: s.update(image=external_view(
                    w, 320, 240)))
                results.append(run_trial(world, name, spec.grasp, seed, table, snapshot=keep))
                if shot and (results[-1]['held'] or seed == trials - 1):
                    cv2.imwrite(path, shot['image'][:, :, ::-1])
                    saved = True
            held = sum(r['held'] for r in results)
            rows.append(dict(object=name, grasp=spec.grasp, trials=trials, held=held,
                             success=held / trials,
                             median_moved_cm=round(100 * sorted(
                                 r['moved_m'] for r in results)[trials // 2], 2),
                             seconds=round(time.perf_counter() - start, 1), snapshot=path))
            print(f'  {name:18s} {spec.grasp:12s} held {held:2d}/{trials}', flush=True)
    finally:
        world.close()
    return rows


def montage(paths, out_path, columns=4, scale=0.6):
    """Tile the snapshots (scaled) into one small PNG."""
    import cv2
    import numpy as np
    images = [cv2.imread(p) for p in paths if os.path.exists(p)]
    images = [cv2.resize(i, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
              for i in images]
    if not images:
        return None
    blank = np.full_like(images[0], 255)
    while len(images) % columns:
        images.append(blank)
    rows = [np.hstack(images[i:i + columns]) for i in range(0, len(images), columns)]
    cv2.imwrite(out_path, np.vstack(rows))
    return out_path


def dataset_montage(out_path, per_object=4, seed=0):
    """Render a few render_dataset images per object (80x60) and tile them, a row each."""
    import cv2
    import numpy as np

    from amph_sim.dataset import render_scene, scene_for
    from amph_sim.objects import OBJECT_NAMES
    from amph_sim.world import World
    world = World(collision=False)
    rows = []
    try:
        for name in OBJECT_NAMES:
            world.load_object(name)
            scenes = [dict(scene_for(seed, name, k), noise=0.0) for k in range(per_object)]
            rows.append(np.hstack([render_scene(world, scene, 80, 60) for scene in scenes]))
    finally:
        world.close()
    cv2.imwrite(out_path, np.vstack(rows)[:, :, ::-1])
    return out_path


def main():
    """Run the benchmark and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--trials', type=int, default=20)
    parser.add_argument('--quick', action='store_true', help='2 trials per pair')
    parser.add_argument('--docs', action='store_true',
                        help='also write docs/img/sim_grasps.png and docs/img/sim_dataset.png')
    args = parser.parse_args()
    trials = 2 if args.quick else args.trials
    out_dir = os.path.join(TOP, 'out', 'sim')
    os.makedirs(out_dir, exist_ok=True)
    os.makedirs(os.path.join(TOP, 'out', 'bench'), exist_ok=True)
    machine_info = machine()
    print(f'machine: {machine_info}')
    from amph_sim.tendon import HandParams
    before, before_bare = real_time_factor(solver_residual=1e-7)
    print(f'real-time factor, previous solver setting (all 50 iterations every step): '
          f'{before:.1f}x   [plain pybullet, same motion: {before_bare:.1f}x]')
    tendon, bare = real_time_factor()
    print(f'real-time factor (240 Hz, hand + tendons + mug, headless, 1 core): {tendon:.1f}x'
          f'   [plain pybullet, same motion: {bare:.1f}x]   goal >= 20x')
    fast, fast_bare = real_time_factor(solver_iterations=10, hinge_friction=False,
                                       hand_params=HandParams(pid_divider=2))
    print(f'  fast settings (10 solver iterations, no hinge friction, PIDs at 120 Hz; the dice '
          f'pinch drops without hinge friction): {fast:.1f}x   [plain pybullet: {fast_bare:.1f}x]')
    fps = camera_fps()
    for size, value in fps.items():
        print(f'palm camera {size}: {value:.0f} fps (TinyRenderer, CPU)')
    print(f'grasp success ({trials} trials per pair, goal >= 90 %):')
    rows = grasp_success(trials, out_dir)
    picture = montage([r['snapshot'] for r in rows], os.path.join(out_dir, 'grasps.png'))
    print('\n| object | grasp | held | success |\n| --- | --- | --- | --- |')
    for r in rows:
        print(f'| {r["object"]} | {r["grasp"]} | {r["held"]}/{r["trials"]} | '
              f'{100 * r["success"]:.0f} % |')
    machine_info['load_average_1min_end'] = round(os.getloadavg()[0], 2)
    result = dict(machine=machine_info, real_time_factor=round(tendon, 2),
                  baseline_bare_pybullet_rtf=round(bare, 2), rtf_goal=20,
                  real_time_factor_previous_settings=round(before, 2),
                  baseline_bare_pybullet_rtf_previous_settings=round(before_bare, 2),
                  real_time_factor_fast_settings=round(fast, 2),
                  baseline_bare_pybullet_rtf_fast_settings=round(fast_bare, 2),
                  camera_fps={k: round(v, 1) for k, v in fps.items()},
                  grasp_trials_per_pair=trials, grasp_success=rows, success_goal=0.9,
                  montage=picture)
    if args.docs:
        import shutil
        os.makedirs(os.path.join(TOP, 'docs', 'img'), exist_ok=True)
        if picture:
            shutil.copy(picture, os.path.join(TOP, 'docs', 'img', 'sim_grasps.png'))
        dataset_montage(os.path.join(TOP, 'docs', 'img', 'sim_dataset.png'))
    write_json(result, os.path.join(TOP, 'out', 'bench', 'bench_sim.json'))


if __name__ == '__main__':
    main()

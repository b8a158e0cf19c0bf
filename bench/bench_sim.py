"""Benchmark of the simulation: real-time factor, palm-camera fps, grasp success per pair.

    python bench/bench_sim.py [--trials 20] [--quick]

Prints a table and writes out/bench/bench_sim.json; PNGs of the hand holding each object go
to out/sim/grasp_<object>.png and a montage to out/sim/grasps.png. Baseline in the same
run: the same scene stepped by bare pybullet, without the tendon/motor model.
"""

import argparse
import contextlib
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
TOP = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(TOP, 'src', 'amph_sim'))

from benchlib import machine, write_json  # noqa: E402


@contextlib.contextmanager
def _decomposition(vhacd_mug=False):
    """Collide the mug as V-HACD's 25 parts (vhacd_mug) instead of objects.py's 16."""
    from amph_sim import objects
    saved = objects.HAND_MADE_PARTS.pop('025_mug') if vhacd_mug else None
    try:
        yield
    finally:
        if saved is not None:
            objects.HAND_MADE_PARTS['025_mug'] = saved


def _world(**options):
    """Return a World with `options` (vhacd_mug: see _decomposition)."""
    from amph_sim.world import World
    vhacd_mug = options.pop('vhacd_mug', False)
    world = World(**options)
    world.vhacd_mug = vhacd_mug
    return world


def _place(world, name, **kwargs):
    with _decomposition(getattr(world, 'vhacd_mug', False)):
        return world.place_object(name, **kwargs)


def real_time_factor(seconds=10.0, hand_params=None, clock=time.perf_counter, seed=None,
                     **world_options):
    """Return (RTF with tendons, RTF of plain pybullet on the same motion) for the mug grasp.

    Run 1: the tendon hand (motors, encoders, PIDs, cords, springs) closes the cylindrical
    grasp on the mug and holds it; the joint torques of every step are recorded. Run 2: a
    fresh, identical world replays those torques with nothing but pybullet calls (one
    setJointMotorControlArray and one stepSimulation per step): plain PyBullet on the same
    scene and the same motion, so the difference is the cost of our per-step Python.
    clock: time.perf_counter (wall, the default) or time.thread_time (this thread's CPU
    time: less sensitive to other jobs on a shared machine). seed: the mug at a trial's
    randomised pose (World.place_object) instead of the nominal one.
    """
    import pybullet as pb

    from amph_control.postures import load_postures, MOTOR_NAMES
    steps = int(seconds * 240)
    recorded = []
    rates = []
    for replay in (False, True):
        world = _world(hand_params=hand_params, **world_options)
        try:
            _place(world, '025_mug', randomize=seed is not None, seed=seed or 0)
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
                start = clock()
                world.step(steps)
            else:
                chains, c = world._chains, world.client
                start = clock()
                for torques in recorded:
                    for body, indices, part in chains:
                        pb.setJointMotorControlArray(body, indices, pb.TORQUE_CONTROL,
                                                     forces=torques[part], physicsClientId=c)
                    pb.stepSimulation(physicsClientId=c)
            rates.append(steps * world.timestep / (clock() - start))
        finally:
            world.close()
    return tuple(rates)


def _touching(world):
    """Return whether any of the hand's bodies touches the object."""
    import pybullet as pb
    return any(pb.getContactPoints(body, world.object, physicsClientId=world.client)
               for body in world.hand_bodies)


def step_breakdown(seconds=4.0, obj='025_mug', grasp='cylindrical', **world_options):
    """Split the per-step time of a grasp into physics, tendon model and joint I/O.

    The World.step loop, timed part by part (thread CPU time, so other jobs on a shared
    machine count less): pb.stepSimulation; our tendon/motor/PID model (step_lists);
    reading the joints and writing the torques. Steps are binned by whether the hand
    touched the object before them ('contact') or not ('free': the fingers still closing,
    or no object). Returns {bin: {steps, us_per_step, physics_us, model_us, io_us, rtf}}.
    """
    import pybullet as pb

    from amph_control.postures import load_postures, MOTOR_NAMES
    clock = time.thread_time
    world = _world(**world_options)
    bins = {}
    try:
        if obj:
            _place(world, obj)
        world.step(10)
        world.set_setpoints(dict(zip(MOTOR_NAMES, load_postures()[grasp].targets)))
        c, dt = world.client, world.timestep
        names, model_step = world.joint_names, world.model.step_lists
        for _ in range(int(seconds / dt)):
            touching = bool(obj) and _touching(world)
            t0 = clock()
            states = world.joint_states()
            t1 = clock()
            torques = model_step(names, [s[0] for s in states], [s[1] for s in states], dt)
            t2 = clock()
            world.apply_torques(torques)
            t3 = clock()
            pb.stepSimulation(physicsClientId=c)
            t4 = clock()
            b = bins.setdefault('contact' if touching else 'free', [0, 0.0, 0.0, 0.0])
            b[0] += 1
            b[1] += t4 - t3
            b[2] += t2 - t1
            b[3] += (t1 - t0) + (t3 - t2)
    finally:
        world.close()
    out = {}
    for key, (n, physics, model, io) in bins.items():
        total = physics + model + io
        out[key] = dict(steps=n, us_per_step=round(1e6 * total / n, 1),
                        physics_us=round(1e6 * physics / n, 1),
                        model_us=round(1e6 * model / n, 1), io_us=round(1e6 * io / n, 1),
                        rtf=round(n * dt / total, 1))
    return out


def solver_rows(world):
    """Count the constraint rows Bullet's multibody solver gets this step, by kind.

    Bullet's rules (btMultiBodyConstraintSolver, pybullet 3.2): the hand's base constraint
    (JOINT_FIXED) is 6 rows (on the mount, World(base='mount'): its 3 slides' position
    motors); pybullet gives every revolute joint a velocity motor, one row
    (World's hinge friction; with a zero force, as hinge_friction=False leaves it, the free
    hand closing steps in 67 instead of 115 us, thread CPU at load 2.7, so those rows are
    counted as none); a joint limit
    is a row only while the joint is at or beyond it; each contact point is a normal row
    and two friction rows, plus a spinning-friction row and two rolling-friction rows when
    the pair's combined spinning or rolling friction is above zero (a manifold holds at
    most 4 points, all of which get them). Contact points: pb.getContactPoints (every
    point of every manifold, touching or within the contact threshold).
    """
    import pybullet as pb
    c = world.client
    limits = 0
    for name, state in zip(world.joint_names, world.joint_states()):
        info = pb.getJointInfo(world.joint_body[name], world.joint_index[name],
                               physicsClientId=c)
        limits += (state[0] <= info[8]) + (state[0] >= info[9])
    cache = {}

    def dynamics(body, link):
        if (body, link) not in cache:
            d = pb.getDynamicsInfo(body, link, physicsClientId=c)
            cache[body, link] = (d[1], d[7], d[6])     # lateral, spinning, rolling
        return cache[body, link]
    points = pb.getContactPoints(physicsClientId=c)
    # The floating base's constraint is 6 rows; the mount's slides a motor row each.
    base = 6 if world.base_constraint is not None else len(world._slides)
    rows = dict(base=base, motors=len(world._indices) if world.hinge_friction else 0,
                limits=limits, contact_points=len(points), normal=0, friction=0,
                spinning=0, rolling=0)
    for p in points:
        (f0, s0, r0), (f1, s1, r1) = dynamics(p[1], p[3]), dynamics(p[2], p[4])
        rows['normal'] += 1
        rows['friction'] += 2
        rows['spinning'] += int(s0 * f1 + s1 * f0 > 0)
        rows['rolling'] += 2 * int(r0 * f1 + r1 * f0 > 0)
    rows['total'] = sum(v for k, v in rows.items() if k != 'contact_points')
    return rows


def rows_table(names, seeds=(0, 1, 2, 3), seconds=10.0):
    """Average solver rows per step (solver_rows) of the mug routine, by setting and phase.

    The mug routine of real_time_factor (cylindrical grasp closing, then holding), at each
    trial seed's pose; steps binned as in step_breakdown: 'contact' once the hand touches
    the mug, 'free' before. Also the solver's iterations (reportSolverAnalytics) and the
    thread-CPU microseconds of pb.stepSimulation. Returns {name: {bin: {...}}}.
    """
    import pybullet as pb

    from amph_control.postures import load_postures, MOTOR_NAMES
    settings, out = _settings(), {}
    for name in names:
        bins = {}
        for seed in seeds:
            world = _world(**settings[name])
            try:
                c = world.client
                pb.setPhysicsEngineParameter(reportSolverAnalytics=1, physicsClientId=c)
                _place(world, '025_mug', randomize=True, seed=seed)
                world.step(10)
                world.set_setpoints(dict(zip(MOTOR_NAMES,
                                             load_postures()['cylindrical'].targets)))
                names_, dt = world.joint_names, world.timestep
                for _ in range(int(seconds / dt)):
                    rows = solver_rows(world)
                    touching = _touching(world)
                    states = world.joint_states()
                    torques = world.model.step_lists(names_, [s[0] for s in states],
                                                     [s[1] for s in states], dt)
                    world.apply_torques(torques)
                    t0 = time.thread_time()
                    analytics = pb.stepSimulation(physicsClientId=c)
                    rows['step_us'] = 1e6 * (time.thread_time() - t0)
                    rows['iterations'] = max((a['numIterationsUsed'] for a in analytics),
                                             default=0)
                    b = bins.setdefault('contact' if touching else 'free', {})
                    for k, v in rows.items():
                        b[k] = b.get(k, 0) + v
                    b['steps'] = b.get('steps', 0) + 1
            finally:
                world.close()
        out[name] = {key: dict({k: round(v / b['steps'], 1) for k, v in b.items()
                                if k != 'steps'}, steps=b['steps'])
                     for key, b in bins.items()}
    kinds = ('base', 'motors', 'limits', 'normal', 'friction', 'spinning', 'rolling', 'total')
    print(f'solver rows per step, mug routine at seeds {seeds[0]}-{seeds[-1]} (averages):')
    print(f'  {"setting":20s} {"phase":8s} {"points":>6s} ' + ' '.join(f'{k:>8s}' for k in kinds)
          + f' {"iters":>6s} {"us":>6s}')
    for name, phases in out.items():
        for phase, r in sorted(phases.items()):
            print(f'  {name:20s} {phase:8s} {r["contact_points"]:6.1f} '
                  + ' '.join(f'{r[k]:8.1f}' for k in kinds)
                  + f' {r["iterations"]:6.1f} {r["step_us"]:6.0f}', flush=True)
    return out


def cord_modes(angles=(0.0, 0.5), rate=240.0, **world_options):
    """Return the fastest mode of each cord's finger, as omega * dt at `rate` Hz.

    For each tendon, the finger's joints (the hand's mass matrix, pb.calculateMassMatrix,
    at every joint at each of `angles` rad; base and other fingers held) against the cord
    (stiffness x moment arms x moment arms) and the joint springs: omega^2 is the largest
    eigenvalue of M^-1 K. The torques the tendon model applies are explicit in PyBullet's
    semi-implicit Euler step, which diverges for omega * dt > 2. Also each finger's last
    link's inertia about its joint and the largest viscous coefficient an explicit torque
    could add there and stay stable alone (b dt / I < 2). Returns {angle: {tendon: {...}}}.
    """
    import numpy as np
    import pybullet as pb

    from amph_sim.hand_model import TENDON_JOINTS
    from amph_sim.world import _quiet_stdout
    world = _world(**world_options)
    out = {}
    try:
        c, hand = world.client, world.hand
        movable = [i for i in range(pb.getNumJoints(hand, physicsClientId=c))
                   if pb.getJointInfo(hand, i, physicsClientId=c)[2] != pb.JOINT_FIXED]
        params = world.model.params
        for angle in angles:
            with _quiet_stdout():      # Bullet's note that the thumb's axis is not unit
                mass = np.array(pb.calculateMassMatrix(hand, [float(angle)] * len(movable),
                                                       physicsClientId=c))
            joints_m = mass[-len(movable):, -len(movable):]
            rows = {}
            for motor, joints in TENDON_JOINTS.items():
                tendon = params.tendon_params(motor)
                cols = [movable.index(world.joint_index[j]) for j in joints]
                arms = np.array(tendon.moment_arms)
                stiffness = (tendon.stiffness * np.outer(arms, arms)
                             + params.spring.stiffness * np.eye(len(arms)))
                sub = joints_m[np.ix_(cols, cols)]
                omega = float(np.sqrt(np.linalg.eigvals(np.linalg.solve(sub, stiffness))
                                      .real.max()))
                inertia = float(sub[-1, -1])
                rows[motor] = dict(omega_dt=round(omega / rate, 2),
                                   last_link_inertia=float(f'{inertia:.3g}'),
                                   explicit_damping_max=float(f'{2 * inertia * rate:.3g}'))
            out[str(angle)] = rows
    finally:
        world.close()
    print(f'cord modes at {rate:g} Hz (explicit torques diverge above omega*dt = 2):')
    for angle, rows in out.items():
        print(f'  joints at {angle} rad: ' + ', '.join(
            f'{m} {r["omega_dt"]:.2f} (I {r["last_link_inertia"]:.2g}, b < '
            f'{r["explicit_damping_max"]:.2g})' for m, r in rows.items()))
    return out


def _settings():
    """Named World settings of the RTF table: the current default first."""
    from amph_sim.tendon import HandParams
    fast = dict(solver_iterations=10, hinge_friction=False, hand_params=HandParams(pid_divider=2))
    return {
        'default': {},
        # The hand on a fixed mount with three slides instead of a floating base.
        'mount_base': dict(base='mount'),
        # The hand fixed in the simulation's frame (the world moves round it instead): its
        # one multibody on a fixed base, or split into the palm and a multibody per finger.
        'fixed_base': dict(base='fixed'),
        'split_hand': dict(base='split'),
        # The hand's links in a collision group of their own (the hand half of
        # lean_broadphase): trials independent of the ones before them in a World.
        'hand_group': dict(hand_group=True),
        # The little finger's phalanges with twice a solid cylinder's inertia (instead of the
        # default 1.5x, hand_model.INERTIA_SCALE; the tips' mass on top either way).
        'little_inertia_2x': dict(inertia_scale={'little': 2.0}),
        # The hand before the hinge-limit fix (issue #3): solid-cylinder phalanges without
        # the tips' mass, every cord on the index's moment arms, Bullet's split impulse on.
        'before_hinge_fix': dict(inertia_scale={}, tip_mass=False, split_impulse=True,
                                 hand_params=HandParams(arm_scale={})),
        # One part of the fix at a time taken back.
        'split_impulse': dict(split_impulse=True),
        'no_tip_mass': dict(tip_mass=False),
        'no_little_armature': dict(inertia_scale={}),
        'index_moment_arms': dict(hand_params=HandParams(arm_scale={})),
        # The floor a slab and the hand's links in a collision group of their own (no
        # broadphase pairs among themselves; world.LEAN_BROADPHASE).
        'lean_broadphase': dict(lean_broadphase=True),
        # Bullet's pyramid friction instead of its implicit friction cone.
        'no_cone_friction': dict(cone_friction=False),
        'mug_vhacd': dict(vhacd_mug=True),
        'previous_default': dict(vhacd_mug=True, solver_residual=1e-3),
        'all_50_iterations': dict(solver_residual=1e-7),
        'residual_1e-3': dict(solver_residual=1e-3),
        'residual_1e-2': dict(solver_residual=1e-2),
        'residual_1e-1': dict(solver_residual=1e-1),
        'iterations_30': dict(solver_iterations=30),
        'iterations_20': dict(solver_iterations=20),
        'iterations_10': dict(solver_iterations=10),
        'no_hinge_friction': dict(hinge_friction=False),
        'no_rolling_friction': dict(rolling_friction=0.0),
        'rolling_1e-4': dict(rolling_friction=1e-4),
        'no_spinning_friction': dict(spinning_friction=0.0),
        'contact_threshold_2mm': dict(contact_threshold=0.002),
        'no_rolling_2mm': dict(rolling_friction=0.0, contact_threshold=0.002),
        'pids_120hz': dict(hand_params=HandParams(pid_divider=2)),
        'fast': fast,
        'fastest': dict(fast, rolling_friction=0.0, contact_threshold=0.002),
        'implicit_cylinders': dict(implicit_cylinders=True),
        'hull_cylinders': dict(implicit_cylinders=False),
        # The hinge friction applied by the tendon model instead of the velocity motors, as
        # a damper saturating at the friction: 1e-4 N m s/rad, half the largest an explicit
        # torque on the little finger's distal phalanx could take (--cord-modes).
        'explicit_hinge_friction': dict(hinge_friction=False,
                                        hand_params=HandParams(explicit_friction_damping=1e-4)),
    }


SETTINGS = ('default', 'previous_default', 'mug_vhacd', 'all_50_iterations', 'residual_1e-3',
            'residual_1e-2', 'residual_1e-1', 'iterations_30', 'iterations_20', 'iterations_10',
            'no_hinge_friction', 'no_rolling_friction', 'rolling_1e-4', 'contact_threshold_2mm',
            'no_rolling_2mm', 'pids_120hz', 'fast', 'fastest', 'implicit_cylinders',
            'hull_cylinders', 'explicit_hinge_friction', 'no_spinning_friction',
            'mount_base', 'little_inertia_2x', 'lean_broadphase', 'before_hinge_fix',
            'split_impulse', 'no_tip_mass', 'no_little_armature', 'index_moment_arms',
            'no_cone_friction', 'fixed_base', 'split_hand', 'hand_group')


def rtf_section():
    """Measure the RTF of every named setting and the per-step breakdown; print a table.

    Each setting runs the same mug routine (real_time_factor) in this process, one after
    the other, so they share the machine's load; wall-clock and thread-CPU figures both.
    """
    settings = _settings()
    rows = {}
    print('real-time factor, mug cylindrical grasp (240 Hz, tendons, headless, 1 core; '
          'goal >= 20x); [plain pybullet replaying the same torques]')
    print(f'  {"setting":24s} {"wall":>6s} {"[bare]":>7s} {"cpu":>6s} {"[bare]":>7s}')
    for name in SETTINGS:
        wall, bare = real_time_factor(**settings[name])
        cpu, cpu_bare = real_time_factor(clock=time.thread_time, **settings[name])
        rows[name] = dict(rtf_wall=round(wall, 2), bare_wall=round(bare, 2),
                          rtf_cpu=round(cpu, 2), bare_cpu=round(cpu_bare, 2))
        print(f'  {name:24s} {wall:5.1f}x {bare:6.1f}x {cpu:5.1f}x {cpu_bare:6.1f}x', flush=True)
    breakdown = {}
    for label, obj in (('mug', '025_mug'), ('no_object', None)):
        for bin_name, b in step_breakdown(obj=obj).items():
            breakdown[f'{label}_{bin_name}'] = b
    print('per-step time (thread CPU, default settings): physics = pb.stepSimulation, '
          'model = tendons/motors/PIDs, io = joint states + torques')
    for key, b in breakdown.items():
        print(f'  {key:18s} {b["steps"]:5d} steps {b["us_per_step"]:6.0f} us = physics '
              f'{b["physics_us"]:.0f} + model {b["model_us"]:.0f} + io {b["io_us"]:.0f}   '
              f'({b["rtf"]:.1f}x)')
    default = rows['default']
    return dict(default=default, settings=rows, step_breakdown=breakdown,
                real_time_factor=default['rtf_wall'],
                baseline_bare_pybullet_rtf=default['bare_wall'])


def rtf_compare(names, repeats=5, seconds=10.0, seeded=False):
    """Thread-CPU RTF of the mug routine for each named setting, interleaved, `repeats` times.

    One real_time_factor run (tendons and the bare replay) per setting per round, the
    settings taking turns, so a change of the machine's load hits all of them alike; the
    median of the rounds is reported (the single table above swings by 20-40 % on a
    loaded 2-core machine). seeded: round k places the mug at trial seed k's pose (the
    grasp's contacts, and so its cost, differ from pose to pose). Returns {name: {rtf_cpu,
    bare_cpu, rounds}}.
    """
    settings = _settings()
    rounds = {name: [] for name in names}
    for k in range(repeats):
        for name in names:
            rounds[name].append(real_time_factor(seconds, clock=time.thread_time,
                                                 seed=k if seeded else None,
                                                 **settings[name]))
    out = {}
    print(f'real-time factor (thread CPU), median of {repeats} interleaved rounds'
          f'{" (mug at seeds 0-%d)" % (repeats - 1) if seeded else " (nominal pose)"}:')
    for name in names:
        tendon = sorted(r[0] for r in rounds[name])
        bare = sorted(r[1] for r in rounds[name])
        out[name] = dict(rtf_cpu=round(tendon[repeats // 2], 2),
                         bare_cpu=round(bare[repeats // 2], 2),
                         rounds=[round(r[0], 2) for r in rounds[name]])
        print(f'  {name:24s} {out[name]["rtf_cpu"]:5.1f}x  [bare {out[name]["bare_cpu"]:5.1f}x]'
              f'  rounds {" ".join(f"{r:.1f}" for r in out[name]["rounds"])}', flush=True)
    return out


def settings_grasps(names, trials, first_seed=0, only=None):
    """Grasp trials of every paper pair under each named setting (a World per trial).

    Seeds first_seed .. first_seed + trials - 1; only: a list of object names (default all).
    """
    from amph_control.postures import load_postures
    from amph_sim.objects import OBJECTS
    from amph_sim.trial import run_trial
    settings, table, out = _settings(), load_postures(), {}
    for name in names:
        held = {}
        for obj, spec in OBJECTS.items():
            if only and obj not in only:
                continue
            held[obj] = 0
            for seed in range(first_seed, first_seed + trials):
                world = _world(**settings[name])
                try:
                    with _decomposition(world.vhacd_mug):
                        held[obj] += run_trial(world, obj, spec.grasp, seed, table)['held']
                finally:
                    world.close()
        out[name] = held
        print(f'  grasps with {name}: ' + ', '.join(f'{o} {h}/{trials}'
                                                    for o, h in held.items()), flush=True)
    return out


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
    """Run `trials` trials of each paper pair; return rows and write the snapshots.

    Each trial in a World of its own, as grasp_trial runs them (a trial's outcome is its
    seed's).
    """
    import cv2

    from amph_control.postures import load_postures
    from amph_sim.objects import OBJECTS
    from amph_sim.snapshot import external_view
    from amph_sim.trial import run_trial
    from amph_sim.world import World
    table = load_postures()
    rows = []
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
            world = World()
            try:
                results.append(run_trial(world, name, spec.grasp, seed, table,
                                         snapshot=keep))
            finally:
                world.close()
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

    from amph_sim.dataset import render_scene, scene_in_world
    from amph_sim.objects import OBJECT_NAMES
    from amph_sim.world import World
    world = World(collision=False)
    rows = []
    try:
        for name in OBJECT_NAMES:
            world.load_object(name)
            scenes = [dict(scene_in_world(world, seed, name, k), noise=0.0)
                      for k in range(per_object)]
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
    parser.add_argument('--rtf-only', action='store_true',
                        help='only the real-time factor part (out/bench/bench_sim_rtf.json)')
    parser.add_argument('--settings-grasps', nargs='+', metavar='NAME',
                        choices=sorted(SETTINGS),
                        help='also run the grasp trials of every paper pair (a fresh world '
                        'per object, as grasp_trial does) with these named settings')
    parser.add_argument('--first-seed', type=int, default=0,
                        help='--settings-grasps: seeds FIRST .. FIRST + trials - 1')
    parser.add_argument('--objects', nargs='+', metavar='OBJECT',
                        help='--settings-grasps: only these objects')
    parser.add_argument('--no-rtf', action='store_true',
                        help='--settings-grasps: skip the RTF table')
    parser.add_argument('--compare', nargs='+', metavar='NAME', choices=sorted(SETTINGS),
                        help='only the RTF of these settings, interleaved rounds, median '
                        '(out/bench/bench_sim_compare.json)')
    parser.add_argument('--repeats', type=int, default=5, help='--compare: rounds')
    parser.add_argument('--seeded', action='store_true',
                        help='--compare: round k with the mug at trial seed k')
    parser.add_argument('--rows', nargs='+', metavar='NAME', choices=sorted(SETTINGS),
                        help='only the solver rows per step of these settings '
                        '(out/bench/bench_sim_rows.json)')
    parser.add_argument('--cord-modes', action='store_true',
                        help='only the cords\' fastest modes (omega * dt; '
                        'out/bench/bench_sim_cord_modes.json)')
    parser.add_argument('--docs', action='store_true',
                        help='also write docs/img/sim_grasps.png and docs/img/sim_dataset.png')
    args = parser.parse_args()
    trials = 2 if args.quick else args.trials
    out_dir = os.path.join(TOP, 'out', 'sim')
    os.makedirs(out_dir, exist_ok=True)
    os.makedirs(os.path.join(TOP, 'out', 'bench'), exist_ok=True)
    machine_info = machine()
    print(f'machine: {machine_info}')
    if args.cord_modes:
        write_json(dict(machine=machine_info, cord_modes=cord_modes()),
                   os.path.join(TOP, 'out', 'bench', 'bench_sim_cord_modes.json'))
        return
    if args.rows:
        result = dict(machine=machine_info, rows=rows_table(args.rows))
        machine_info['load_average_1min_end'] = round(os.getloadavg()[0], 2)
        write_json(result, os.path.join(TOP, 'out', 'bench', 'bench_sim_rows.json'))
        return
    if args.compare:
        result = dict(machine=machine_info, rtf_goal=20,
                      compare=rtf_compare(args.compare, args.repeats, seeded=args.seeded),
                      seeded=args.seeded)
        machine_info['load_average_1min_end'] = round(os.getloadavg()[0], 2)
        name = 'bench_sim_compare_seeded' if args.seeded else 'bench_sim_compare'
        write_json(result, os.path.join(TOP, 'out', 'bench', f'{name}.json'))
        return
    if args.no_rtf and args.settings_grasps:
        rtf = {}
    else:
        rtf = rtf_section()
        tendon, bare = rtf['default']['rtf_wall'], rtf['default']['bare_wall']
    if args.rtf_only or args.settings_grasps:
        result = dict(machine=machine_info, rtf_goal=20, **rtf)
        if args.settings_grasps:
            result['settings_grasps'] = settings_grasps(args.settings_grasps, trials,
                                                        args.first_seed, args.objects)
            result['settings_grasps_seeds'] = [args.first_seed, args.first_seed + trials - 1]
        machine_info['load_average_1min_end'] = round(os.getloadavg()[0], 2)
        name = 'bench_sim_rtf' if rtf else 'bench_sim_grasps'
        write_json(result, os.path.join(TOP, 'out', 'bench', f'{name}.json'))
        return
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
                  rtf_settings=rtf['settings'], step_breakdown=rtf['step_breakdown'],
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

"""The PyBullet world: the tendon-driven hand, a stand with one YCB object, the palm camera.

No rclpy: the simulator node, grasp_trial and render_dataset all build on World.
The hand hangs in a "handshake" pose (palm facing world +x, thumb up, fingers towards
world -y), held by a fixed constraint that grasp trials move to lift and shake. Objects
stand upright on a thin stand in front of the palm. Physics 240 Hz by default.
"""

import contextlib
import math
import os
import random

import numpy as np
import pybullet as pb

from amph_control.postures import MOTOR_NAMES

from amph_sim import hand_model, objects
from amph_sim.tendon import TendonHand

#: Where the palm frame sits in the world, and its axes (palm x, y, z in world coords).
HAND_POSITION = (0.0, 0.0, 0.45)
HAND_AXES = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))
#: Point of the palm frame that objects are offered to: on the palm's surface (x), between
#: the index and ring fingers (y), at the proximal phalanges (z). Objects are placed with
#: their near face GRASP_GAP in front of it.
GRASP_CENTRE = (0.015, 0.0, 0.10)
GRASP_GAP = 0.006
STAND_SIZE = 0.012
FINGER_FRICTION = 1.2
CAMERA_FOV = 75.0
#: Rolling friction of the fingers and the objects (a World sets it on an object whose URDF
#: has objects.ROLLING_FRICTION, 1e-4), m; 1e-4 before: 0 spares every contact point its two
#: rolling-friction solver rows (see World).
ROLLING_FRICTION = 0.0
#: Spinning (torsional) friction of the fingers, m (an object's is its URDF's, 0.001).
SPINNING_FRICTION = 0.003
#: Bullet's contactBreakingThreshold (its default; process-wide, see World).
CONTACT_THRESHOLD = 0.02
#: Bullet's solverResidualThreshold: the solver stops once the squares of the velocity
#: changes an iteration makes (one per constraint row) sum to less than this ((m/s)^2);
#: 1e-3 before (see World).
SOLVER_RESIDUAL = 0.1
#: Collide the finger links as Bullet's exact cylinders (URDF_USE_IMPLICIT_CYLINDER), padded
#: to the surface of pybullet's default for a URDF cylinder (a convex hull of 2 x 32 points
#: with a 1 mm margin round it, what False keeps): the same fingers, cheaper contacts, but
#: no faster once rolling friction is off (see World).
IMPLICIT_CYLINDERS = False
#: How the hand's base is held and moved: 'floating', a free base held by a fixed
#: constraint that move_hand moves, or 'mount', a fixed mount with three slides (world x,
#: y, z; hand_model.mount_urdf) driven by position motors. The hand only ever translates.
#: The mount spares the 6 floating degrees of freedom and the constraint's 6 rows but adds
#: 3 links and 3 motor rows; measured no faster holding the mug (the mug routine at trial
#: seeds 0-13: solver iterations 16.1 vs 16.6 a step, pb.stepSimulation 366 vs 365 us, thread
#: CPU, load 6.5), and neither was a fixed base (16.2 iterations; at a fixed 20 iterations
#: 268-270 vs 257 us a step), so the base stays floating.
HAND_BASE = 'floating'
#: The bases: HAND_BASE's two, and two that keep the hand fixed in the simulation's frame
#: (HAND_FRAME_BASES): 'fixed', the hand's one multibody on a fixed base, and 'split', one
#: fixed-base multibody for the palm and one for each finger and the thumb
#: (hand_model.split_urdf). There move_hand moves the rest of the world instead: the
#: scene's fixed bodies stand where they are in the world less the hand's travel, and the
#: gravity has the hand's acceleration taken off (World._frame_step).
HAND_BASES = ('floating', 'mount', 'fixed', 'split')
HAND_FRAME_BASES = ('fixed', 'split')
GRAVITY = np.array((0.0, 0.0, -9.81))
#: Where the stand waits while no object is offered.
STAND_AWAY = (0.0, -5.0, -2.0)
#: The hand's links' collision filter group (a bit of pybullet's own: 1 dynamic, 2 static).
HAND_COLLISION_GROUP = 4
#: Collide the floor as a slab, not an infinite plane (whose bounding box overlaps every
#: body's, so the object's compound of hulls is tested against it every step), and put the
#: hand's links in HAND_COLLISION_GROUP (their ~75 mutual broadphase pairs, never collided,
#: leave the pair cache). Collision detection of the held mug 89.9 -> 81.2 us a step (paired
#: on identical states, load 6.6) and the mug routine 9.8x vs 9.6x (30 seeded rounds, load
#: 4.6-6.9): within the rounds' noise. The grasps held 18-20/20 on seeds 0-19, but on
#: seeds 20-59 the pitcher 33 (37 without), the gelatin box 31 (33), the spoon 35 (38) of
#: 40, no block better, and the fingers touched the stand 3-30 times less (mug routine,
#: seeds 0-2; not understood): False.
LEAN_BROADPHASE = False
#: The hand's links in HAND_COLLISION_GROUP (the hand half of LEAN_BROADPHASE, with the
#: infinite floor plane kept). Without it the hand's ~75 mutual pairs sit in Bullet's pair
#: cache, whose order depends on what the hand did before: after a thumb rotation and a
#: reset, an offer's joints 0.1 s later differ by up to 0.016 rad from a fresh World's; with
#: it they are equal to the bit (test_world_base), so a trial does not depend on the trials
#: before it in the same World.
HAND_GROUP = False
#: Bullet's split impulse (its default, on: a deep contact is pushed apart by a
#: position-only correction, which adds no velocity). Bullet's multibody solver takes no
#: such correction for a joint limit: a hinge more than 0.04 rad past its stop (a light
#: phalanx at a cord's pull) stays there, only kept from going further (resting distal
#: joints 0.07-0.13 rad hyperextended, a little finger 0.5 rad). False: every row, limits
#: and contacts, corrects its penetration by the error reduction (erp 0.2 a step) in the
#: velocity solve, so the hinges come back within their limits (test_hinge_limits); the cost
#: is the gelatin box's lateral grasp, whose contacts are then pushed apart by velocity
#: (11/20 held on trial seeds 20-39 against 18/20 with split impulse, the rest of this hand
#: the same). A velocity motor pushing hinges back under split impulse was tried and left
#: them 0.06-0.12 rad past their stops; contact ERP 0.05 or a contact slop of 3-6 mm did not
#: bring the box back (11-13/20). The lateral posture's thumb rotation at 0.25-0.35 instead of
#: 0 holds it 52-54/60 on seeds 0-59 (amph_control's table, not changed here). With the
#: fingertips' mass this hand holds the mug at 15 contact points a step (12.9 before), 444 vs
#: 429 us a contact step (bench_sim.py --rows, load 2): the mug routine 8.2-8.7x real time
#: against 8.5-10.3x before (thread CPU, medians of four interleaved seeded runs, load 2-12).
SPLIT_IMPULSE = False
#: Bullet's implicit friction cone (True, pybullet's default) or its pyramid approximation
#: (False: each contact's two friction rows are clamped on their own, so a diagonal pull
#: meets up to 1.4x the friction). An option, measured and not adopted (22 Dec, bench_sim.py
#: setting no_cone_friction): the mug routine 10.0x against 8.7x real time (thread CPU,
#: median of 14 interleaved seeded rounds, load 2-3.6, 11 of 14 rounds faster), but of 20
#: trials (seeds 0-19) the apple held 10 and the gelatin box 2 (20 and 18 with the cone).
CONE_FRICTION = True
#: The most force (N) the base's constraint or each slide's motor applies.
BASE_FORCE = 2000.0
#: The slides' position gain: each step a slide's motor sets its speed to BASE_GAIN x the
#: distance to its target / timestep, as the floating base's constraint pulls it (Bullet's
#: error reduction, 0.2): the hand follows move_hand's targets with the same lag (about
#: 20 ms) either way.
BASE_GAIN = 0.2


def _matrix_to_quaternion(cols):
    (xx, xy, xz), (yx, yy, yz), (zx, zy, zz) = cols
    m = ((xx, yx, zx), (xy, yy, zy), (xz, yz, zz))
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0:
        s = 0.5 / math.sqrt(trace + 1.0)
        return ((m[2][1] - m[1][2]) * s, (m[0][2] - m[2][0]) * s, (m[1][0] - m[0][1]) * s,
                0.25 / s)
    i = max(range(3), key=lambda k: m[k][k])
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + m[i][i] - m[j][j] - m[k][k])
    q = [0.0, 0.0, 0.0, 0.0]
    q[i] = 0.25 * s
    q[j] = (m[j][i] + m[i][j]) / s
    q[k] = (m[k][i] + m[i][k]) / s
    q[3] = (m[k][j] - m[j][k]) / s
    return tuple(q)


HAND_ORIENTATION = _matrix_to_quaternion(HAND_AXES)


def _write_if_changed(path, text):
    current = None
    if os.path.exists(path):
        with open(path, encoding='utf-8') as stream:
            current = stream.read()
    if current != text:
        objects._atomic_write(path, text)
    return path


def mounted_hand_urdf_path(hand_path):
    """Return a URDF of the hand `hand_path` on its mount (hand_model.mount_urdf), cached.

    The hand is turned to HAND_ORIENTATION on the mount.
    """
    with open(hand_path, encoding='utf-8') as stream:
        hand = stream.read()
    rot = np.array(pb.getMatrixFromQuaternion(HAND_ORIENTATION)).reshape(3, 3)
    text = hand_model.mount_urdf(hand, pb.getEulerFromQuaternion(HAND_ORIENTATION),
                                 tuple(float(v) for v in rot.T @ (0.0, 0.0, 1.0)))
    name = os.path.splitext(os.path.basename(hand_path))[0]
    return _write_if_changed(os.path.join(objects.cache_dir(), f'{name}_mounted.urdf'), text)


def split_hand_urdf_paths(hand_path):
    """Return {part: URDF path} of the hand `hand_path` split at the palm, cached.

    hand_model.split_urdf: the palm (with the camera) and each finger and the thumb on a
    root of its own, all to be loaded with fixed bases at the palm's pose.
    """
    with open(hand_path, encoding='utf-8') as stream:
        parts = hand_model.split_urdf(stream.read())
    name = os.path.splitext(os.path.basename(hand_path))[0]
    return {part: _write_if_changed(os.path.join(objects.cache_dir(), f'{name}_{part}.urdf'),
                                    text)
            for part, text in parts.items()}


def hand_urdf_path(implicit_cylinders=False, inertia_scale=None, tip_mass=None):
    """Return the hand's URDF: the repository's urdf/amph_hand.urdf, else a generated copy.

    implicit_cylinders: a generated copy (in the cache) whose collision cylinders are
    hand_model.URDF_MARGIN wider and longer, for URDF_USE_IMPLICIT_CYLINDER (see World).
    inertia_scale: a generated copy with these phalanx inertia factors ({finger: factor},
    hand_model.generate_urdf) instead of hand_model.INERTIA_SCALE.
    tip_mass: a generated copy with (True) or without (False) the fingertips' mass instead
    of hand_model.TIP_MASS.
    """
    if implicit_cylinders or inertia_scale is not None or tip_mass is not None:
        pad = hand_model.URDF_MARGIN if implicit_cylinders else 0.0
        text = hand_model.generate_urdf(cylinder_pad=pad, inertia_scale=inertia_scale,
                                        tip_mass=tip_mass)
        name = 'amph_hand'
        if implicit_cylinders:
            name += '_implicit_cylinders'
        if inertia_scale is not None:
            name += '_inertia_' + '_'.join(f'{k}{v:g}' for k, v in sorted(inertia_scale.items()))
        tips = hand_model.TIP_MASS if tip_mass is None else tip_mass
        name += '_tips' if tips else '_no_tips'
        return _write_if_changed(os.path.join(objects.cache_dir(), name + '.urdf'), text)
    here = os.path.dirname(os.path.realpath(__file__))
    for up in (2, 3):
        candidate = os.path.join(here, *(['..'] * up), 'urdf', 'amph_hand.urdf')
        if os.path.exists(candidate):
            return os.path.normpath(candidate)
    return _write_if_changed(os.path.join(objects.cache_dir(), 'amph_hand.urdf'),
                             hand_model.generate_urdf())


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (V-HACD prints its progress there)."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, 'wb') as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def vhacd(obj_in, obj_out):
    """Convex decomposition of a mesh with pybullet's V-HACD (quiet)."""
    log = obj_out + '.log'
    with _quiet_stdout():
        pb.vhacd(obj_in, obj_out, log, resolution=50000, concavity=0.002,
                 maxNumVerticesPerCH=32)
    with contextlib.suppress(OSError):
        os.remove(log)


def aimed_rotation(rot, towards, fraction):
    """Return the camera rotation `rot` turned `fraction` of the way to look along `towards`.

    rot's columns are the optical axis (x), image left (y) and image up (z); the turned
    camera keeps its up as close to the old one as it can. fraction 0: rot unchanged.
    """
    rot = np.asarray(rot, dtype=float)
    towards = np.asarray(towards, dtype=float)
    norm = np.linalg.norm(towards)
    if not (fraction > 0 and norm > 1e-9):
        return rot
    x = (1.0 - fraction) * rot[:, 0] + fraction * towards / norm
    x /= np.linalg.norm(x)
    z = rot[:, 2] - (rot[:, 2] @ x) * x
    z /= np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


class World:
    """One PyBullet client with the hand, the stand and at most one object."""

    def __init__(self, gui=False, timestep=1.0 / 240.0, hand_params=None, collision=True,
                 solver_iterations=50, hinge_friction=True, solver_residual=SOLVER_RESIDUAL,
                 rolling_friction=ROLLING_FRICTION, contact_threshold=CONTACT_THRESHOLD,
                 implicit_cylinders=IMPLICIT_CYLINDERS, spinning_friction=None,
                 base=HAND_BASE, inertia_scale=None, lean_broadphase=LEAN_BROADPHASE,
                 split_impulse=SPLIT_IMPULSE, tip_mass=None, cone_friction=CONE_FRICTION,
                 hand_group=HAND_GROUP):
        """Connect pybullet and build the scene.

        solver_iterations, solver_residual, hinge_friction, rolling_friction and
        contact_threshold trade fidelity for speed: the grasps were measured with the
        defaults (up to 50 iterations, stopping early once an iteration's residual is
        below solver_residual, SOLVER_RESIDUAL: holding the mug, 17 iterations on average
        where 1e-3 took 41 (half of the steps all 50), 1.3x faster, the grasps as good;
        hinge friction as velocity motors; rolling friction ROLLING_FRICTION, 0, on the
        fingers and the object: holding the mug that spares 25 of 97 rows a step, the mug
        routine 14.5x real time where 1e-4 ran 12.6x (thread CPU, median of 14 seeded
        rounds, load 0.3-0.9; 12.7x vs 10.9x at load 5), every grasp pair still at 18/20
        or more; contact_threshold is Bullet's
        contactBreakingThreshold, 0.02: the margin of every bounding box and the scale of
        how far apart contact points are made and kept before bodies touch, 0.002 makes
        them only at touching). The grasp outcomes
        are chaotic in these settings: bench/bench_sim.py measures what each one buys and
        costs. contact_threshold is process-wide in Bullet (gContactBreakingThreshold):
        every World sets it, so the latest World's value holds for all of a process.
        implicit_cylinders (default IMPLICIT_CYLINDERS, False: pybullet's hulls): the finger
        cylinders collide as exact cylinders hand_model.URDF_MARGIN (1 mm) wider and longer
        than they look, which is where the hulls collide, so the fingers keep their
        surface; with rolling friction 1e-4 the mug routine ran 8 % faster (11.2x vs 10.4x,
        median of 14 seeded rounds), without it no faster (12.8x vs 12.7x); the grasps hold
        as well (bench/bench_sim.py's implicit_cylinders and hull_cylinders settings), but a
        hand's joints 0.1 s after an offer differ by up to 0.07 rad from the hulls'.
        spinning_friction: None, the fingers' SPINNING_FRICTION and each object's own; a
        number sets both (0 spares every contact point its spinning-friction row).
        base: HAND_BASE ('mount': slides on a fixed mount, or 'floating': a free base
        held by a constraint; or one of HAND_FRAME_BASES, 'fixed' or 'split': the hand
        fixed in the simulation's frame, whole or as a multibody per finger, and the
        world moved round it); the hand translates the same way in all four (move_hand).
        With the hand fixed in its frame, pybullet's positions are the world's less
        frame_offset (World's own methods take and give world positions), and Bullet's
        velocity damping of the object (0.04) acts on its velocity relative to the hand.
        inertia_scale: the phalanges' inertia factors ({finger: factor}; None:
        hand_model.INERTIA_SCALE, the committed URDF's).
        lean_broadphase: True, the floor collides as a slab under z = 0 and the hand's
        links make no pairs among themselves in the broadphase (HAND_COLLISION_GROUP);
        False (LEAN_BROADPHASE, the default), an infinite plane and pybullet's default
        group. The same kinds of contact either way, visited in another order.
        split_impulse: Bullet's split impulse (SPLIT_IMPULSE); False lets the joint limits
        push a hinge that went past its stop back.
        tip_mass: the fingertips' mass (None: hand_model.TIP_MASS, the committed URDF's).
        cone_friction: Bullet's implicit friction cone (CONE_FRICTION) or, False, its
        pyramid approximation.
        hand_group: the hand's links in HAND_COLLISION_GROUP, out of one another's
        broadphase pairs (HAND_GROUP; always so with lean_broadphase or base 'split').
        The hand before this round: World(inertia_scale={}, tip_mass=False,
        split_impulse=True, hand_params=HandParams(arm_scale={})).
        """
        if base not in HAND_BASES:
            raise ValueError(f'base must be one of {", ".join(HAND_BASES)}, not {base!r}')
        self.base = base
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        self.timestep = float(timestep)
        self.collision = collision
        c = self.client
        pb.setTimeStep(self.timestep, physicsClientId=c)
        pb.setGravity(*GRAVITY, physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=int(solver_iterations),
                                     solverResidualThreshold=float(solver_residual),
                                     contactBreakingThreshold=float(contact_threshold),
                                     useSplitImpulse=int(bool(split_impulse)),
                                     enableConeFriction=int(bool(cone_friction)),
                                     physicsClientId=c)
        self.split_impulse = bool(split_impulse)
        self.rolling_friction = float(rolling_friction)
        self.spinning_friction = None if spinning_friction is None else float(spinning_friction)
        self.lean_broadphase = bool(lean_broadphase)
        if lean_broadphase:
            # A slab under z = 0, not an infinite plane: a plane's bounding box overlaps
            # every body's, so the object's compound of hulls was tested against it every
            # step, 45 cm up.
            plane = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=(3, 3, 0.05),
                                            collisionFramePosition=(0, 0, -0.05),
                                            physicsClientId=c)
        else:
            plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        floor_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(3, 3, 0.001),
                                         rgbaColor=(0.55, 0.5, 0.45, 1), physicsClientId=c)
        self.floor = pb.createMultiBody(0, plane, floor_vis, physicsClientId=c)
        wall_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(0.01, 3, 2),
                                        rgbaColor=(0.8, 0.8, 0.78, 1), physicsClientId=c)
        self.wall = pb.createMultiBody(0, -1, wall_vis, physicsClientId=c)
        side_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(3, 0.01, 2),
                                        rgbaColor=(0.75, 0.78, 0.8, 1), physicsClientId=c)
        self.side_wall = pb.createMultiBody(0, -1, side_vis, physicsClientId=c)
        # Where the scene's fixed bodies stand in the world. With the hand fixed in the
        # simulation's frame (HAND_FRAME_BASES) they stand at these less the hand's travel.
        self._frame_offset = np.zeros(3)
        self._statics = {}
        self._put_static(self.floor, (0.0, 0.0, 0.0))
        self.set_wall_distance(1.2)
        self.stand = None
        self._stand_width = None
        self._make_stand(STAND_SIZE)
        flags = pb.URDF_USE_INERTIA_FROM_FILE
        if implicit_cylinders:
            flags |= pb.URDF_USE_IMPLICIT_CYLINDER
        self.hand_urdf = hand_urdf_path(implicit_cylinders, inertia_scale, tip_mass)
        if base == 'mount':
            self.hand_urdf = mounted_hand_urdf_path(self.hand_urdf)
            bodies = [pb.loadURDF(self.hand_urdf, HAND_POSITION, useFixedBase=True,
                                  flags=flags, physicsClientId=c)]
        elif base == 'floating':
            bodies = [pb.loadURDF(self.hand_urdf, HAND_POSITION, HAND_ORIENTATION,
                                  flags=flags, physicsClientId=c)]
        else:
            # The palm frame where the floating base's constraint holds it: the palm's
            # centre of mass at HAND_POSITION.
            paths = (split_hand_urdf_paths(self.hand_urdf).values() if base == 'split'
                     else [self.hand_urdf])
            bodies = [pb.loadURDF(path, HAND_POSITION, HAND_ORIENTATION, useFixedBase=True,
                                  flags=flags, physicsClientId=c) for path in paths]
            shift = np.array(HAND_POSITION) - pb.getBasePositionAndOrientation(
                bodies[0], physicsClientId=c)[0]
            for body in bodies:
                here = pb.getBasePositionAndOrientation(body, physicsClientId=c)[0]
                pb.resetBasePositionAndOrientation(body, tuple(np.array(here) + shift),
                                                   HAND_ORIENTATION, physicsClientId=c)
        #: The hand's multibody (on base 'split', the palm's; the fingers are in hand_bodies).
        self.hand = bodies[0]
        self.hand_bodies = tuple(bodies)
        self.joint_index = {}
        self.link_index = {}
        #: The body of each joint (joint_index) and link (link_index) by name.
        self.joint_body = {}
        self.link_body = {'palm': self.hand} if base == 'split' else {}
        slides = {}
        for body in bodies:
            for i in range(pb.getNumJoints(body, physicsClientId=c)):
                info = pb.getJointInfo(body, i, physicsClientId=c)
                self.link_index[info[12].decode()] = i
                self.link_body[info[12].decode()] = body
                if info[2] == pb.JOINT_REVOLUTE:
                    self.joint_index[info[1].decode()] = i
                    self.joint_body[info[1].decode()] = body
                elif info[2] == pb.JOINT_PRISMATIC:
                    slides[info[1].decode()] = i
        if base == 'split':
            self.link_index['palm'] = -1
        #: The palm's link (-1: the base) and the mount's slides, world x, y, z (mount only).
        self.palm_link = self.link_index['palm'] if base == 'mount' else -1
        if base == 'mount':
            # The palm's centre of mass at HAND_POSITION, where the constraint holds a
            # floating base's (the base's inertial frame).
            com = pb.getLinkState(self.hand, self.palm_link, computeForwardKinematics=True,
                                  physicsClientId=c)[0]
            self._mount_origin = tuple(h + (h - p) for h, p in zip(HAND_POSITION, com))
            pb.resetBasePositionAndOrientation(self.hand, self._mount_origin, (0, 0, 0, 1),
                                               physicsClientId=c)
        self._slides = [slides[n] for n in hand_model.MOUNT_JOINTS] if slides else []
        hand_links = [(body, i) for body in bodies for i in
                      [-1] + list(range(pb.getNumJoints(body, physicsClientId=c)))]
        carriages = {self.link_index.get(n) for n in ('carriage_x', 'carriage_y')}
        hand_links = [(b, i) for b, i in hand_links if i not in carriages]
        self.joint_names = tuple(self.joint_index)
        self._indices = [self.joint_index[n] for n in self.joint_names]
        #: (body, joint indices, their slice of joint_names) for each of hand_bodies that
        #: has joints, in joint_names order.
        self._chains = []
        for n, name in enumerate(self.joint_names):
            body = self.joint_body[name]
            if not self._chains or self._chains[-1][0] != body:
                self._chains.append((body, [], n))
            self._chains[-1][1].append(self.joint_index[name])
        self._chains = [(b, idx, slice(n, n + len(idx))) for b, idx, n in self._chains]
        if len({b for b, _, _ in self._chains}) != len(self._chains):
            raise ValueError('a body\'s joints are not together in the URDF')
        self.model = TendonHand(hand_params)
        # The hinges' Coulomb friction, solved implicitly by the velocity motors (stable at
        # any timestep); the tendon torques are added on top each step. These implicit
        # motors also damp the cords: with the phalanges' inertia a cord's fastest mode has
        # omega * dt 0.7-1.7 at 240 Hz (explicit springs diverge above 2; the little
        # finger's was 2.5 before the fingertips had mass), and an explicit friction torque
        # instead of them dropped grasps.
        self.hinge_friction = bool(hinge_friction)
        friction = self.model.params.spring.friction if hinge_friction else 0.0
        for body, indices, _ in self._chains:
            pb.setJointMotorControlArray(body, indices, pb.VELOCITY_CONTROL,
                                         targetVelocities=[0.0] * len(indices),
                                         forces=[friction] * len(indices),
                                         physicsClientId=c)
        for body, i in hand_links:
            pb.changeDynamics(body, i, lateralFriction=FINGER_FRICTION,
                              spinningFriction=(SPINNING_FRICTION if spinning_friction is None
                                                else self.spinning_friction),
                              rollingFriction=self.rolling_friction,
                              jointDamping=0.0, physicsClientId=c)
            # The hand never reaches the floor (it hangs 45 cm up and only lifts).
            pb.setCollisionFilterPair(body, self.floor, i, -1, 0, physicsClientId=c)
            # Its links never collide with each other (no URDF_USE_SELF_COLLISION), but as
            # pybullet's default group they made broadphase pairs (about 75, every step
            # checked and turned away in the narrow phase): a group of their own, masked
            # out of their own mask, keeps them out of the pair cache.
            if lean_broadphase or base == 'split' or hand_group:
                # (The split hand's parts would collide with one another otherwise.)
                pb.setCollisionFilterGroupMask(body, i, HAND_COLLISION_GROUP,
                                               0xFFFF & ~HAND_COLLISION_GROUP,
                                               physicsClientId=c)
        self.base_constraint = None
        if base == 'floating':
            self.base_constraint = pb.createConstraint(
                self.hand, -1, -1, -1, pb.JOINT_FIXED, (0, 0, 0), (0, 0, 0), HAND_POSITION,
                childFrameOrientation=HAND_ORIENTATION, physicsClientId=c)
            pb.changeConstraint(self.base_constraint, maxForce=BASE_FORCE,
                                physicsClientId=c)
        self.hand_position = HAND_POSITION
        self._frame_target, self._frame_speed = np.zeros(3), np.zeros(3)
        self._frame_moving = False
        self.object = None
        self.object_name = ''
        self.sim_time = 0.0
        self._angles = {n: 0.0 for n in self.joint_names}
        self._speeds = {n: 0.0 for n in self.joint_names}
        self.reset_hand()

    def close(self):
        """Disconnect the physics client."""
        if self.client is not None:
            pb.disconnect(self.client)
            self.client = None

    # ------------------------------------------------------------------ hand
    def joint_states(self):
        """Return pybullet's joint states of the hand's joints, in joint_names order."""
        c = self.client
        if len(self._chains) == 1:
            return pb.getJointStates(self.hand, self._indices, physicsClientId=c)
        return [state for body, indices, _ in self._chains
                for state in pb.getJointStates(body, indices, physicsClientId=c)]

    def apply_torques(self, torques):
        """Apply joint torques (joint_names order) for the next physics step."""
        c = self.client
        for body, indices, part in self._chains:
            pb.setJointMotorControlArray(body, indices, pb.TORQUE_CONTROL,
                                         forces=torques[part], physicsClientId=c)

    def read_joints(self):
        """Refresh and return the finger joint angles (dict name -> rad)."""
        for name, state in zip(self.joint_names, self.joint_states()):
            self._angles[name] = state[0]
            self._speeds[name] = state[1]
        return dict(self._angles)

    def step(self, n=1):
        """Advance the tendon model and the physics by n timesteps."""
        c = self.client
        names, dt = self.joint_names, self.timestep
        step_lists = self.model.step_lists
        joint_states, apply_torques = self.joint_states, self.apply_torques
        for _ in range(n):
            states = joint_states()
            angles = [s[0] for s in states]
            speeds = [s[1] for s in states]
            apply_torques(step_lists(names, angles, speeds, dt))
            if self._frame_moving:
                self._frame_step()
            pb.stepSimulation(physicsClientId=c)
            self.sim_time += dt
        if n:
            self._angles.update(zip(names, angles))
            self._speeds.update(zip(names, speeds))

    def _frame_step(self):
        """Move the hand's frame one step along its drive (a base in HAND_FRAME_BASES).

        The hand stays where it is in the simulation; its world travel (frame_offset)
        follows move_hand's target as the floating base's constraint and the mount's
        slides do (BASE_GAIN of the distance a step), the scene's fixed bodies stand where
        they are in the world less that travel, and the gravity has the frame's
        acceleration taken off: in the hand's frame, which only translates, that is the
        same motion of the object relative to the hand.
        """
        dt = self.timestep
        offset = self._frame_offset + BASE_GAIN * (self._frame_target - self._frame_offset)
        speed = (offset - self._frame_offset) / dt
        accel = (speed - self._frame_speed) / dt
        if (np.abs(self._frame_target - offset).max() < 1e-9
                and np.abs(speed).max() < 1e-7):
            offset, speed, self._frame_moving = self._frame_target.copy(), speed * 0.0, False
        self._frame_offset, self._frame_speed = offset, speed
        pb.setGravity(*(GRAVITY - accel), physicsClientId=self.client)
        for body, (position, orientation) in self._statics.items():
            pb.resetBasePositionAndOrientation(body, tuple(np.array(position) - offset),
                                               orientation, physicsClientId=self.client)

    def _put_static(self, body, position, orientation=(0.0, 0.0, 0.0, 1.0)):
        """Put a fixed body of the scene (floor, walls, stand) at a world pose."""
        self._statics[body] = (tuple(float(v) for v in position), tuple(orientation))
        pb.resetBasePositionAndOrientation(body, tuple(np.array(position) - self._frame_offset),
                                           orientation, physicsClientId=self.client)

    @property
    def frame_offset(self):
        """Return where the simulation's origin is in the world (m; see HAND_FRAME_BASES).

        Zero unless the hand is fixed in the simulation's frame and move_hand moved it.
        pybullet's own positions (of links, bodies, cameras) are the world's less this.
        """
        return tuple(float(v) for v in self._frame_offset)

    def set_setpoints(self, targets):
        """Set motor targets (dict MOTOR_NAMES -> rad)."""
        self.model.set_setpoints(targets)

    def motor_states(self):
        """Return (positions, velocities, duties) lists in MOTOR_NAMES order."""
        m = self.model
        return ([m.measured[k] for k in MOTOR_NAMES], [m.measured_speed[k] for k in MOTOR_NAMES],
                [m.duty[k] for k in MOTOR_NAMES])

    def move_hand(self, position, orientation=HAND_ORIENTATION):
        """Drive the hand's base towards a world pose (the palm frame's origin there).

        A floating base is pulled there by its constraint; on the mount (which keeps
        HAND_ORIENTATION: it only translates) each slide's position motor moves to the
        offset from HAND_POSITION (BASE_GAIN of the way each step), at most BASE_FORCE.
        """
        self.hand_position = tuple(float(v) for v in position)
        if self.base in HAND_FRAME_BASES:
            if max(abs(a - b) for a, b in zip(orientation, HAND_ORIENTATION)) > 1e-6:
                raise ValueError(f'the hand on base {self.base!r} only translates '
                                 '(orientation HAND_ORIENTATION)')
            target = np.array(self.hand_position) - HAND_POSITION
            if np.abs(target - self._frame_target).max() > 0:
                self._frame_target, self._frame_moving = target, True
            return
        if self.base_constraint is not None:
            pb.changeConstraint(self.base_constraint, jointChildPivot=self.hand_position,
                                jointChildFrameOrientation=orientation, maxForce=BASE_FORCE,
                                physicsClientId=self.client)
            return
        if max(abs(a - b) for a, b in zip(orientation, HAND_ORIENTATION)) > 1e-6:
            raise ValueError('the mounted hand only translates (orientation HAND_ORIENTATION)')
        offsets = [p - h for p, h in zip(self.hand_position, HAND_POSITION)]
        pb.setJointMotorControlArray(self.hand, self._slides, pb.POSITION_CONTROL,
                                     targetPositions=offsets, targetVelocities=[0.0] * 3,
                                     forces=[BASE_FORCE] * 3, positionGains=[BASE_GAIN] * 3,
                                     velocityGains=[1.0] * 3, physicsClientId=self.client)

    def reset_hand(self):
        """Open the hand instantly: joints and motors at zero, base at its home pose."""
        c = self.client
        if self.base_constraint is not None:
            pb.resetBasePositionAndOrientation(self.hand, HAND_POSITION, HAND_ORIENTATION,
                                               physicsClientId=c)
            pb.resetBaseVelocity(self.hand, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        for i in self._slides:
            pb.resetJointState(self.hand, i, 0.0, 0.0, physicsClientId=c)
        for body, indices, _ in self._chains:
            for i in indices:
                pb.resetJointState(body, i, 0.0, 0.0, physicsClientId=c)
        if self.base in HAND_FRAME_BASES:
            if self.object is not None:
                # The object stays where it is in the world, as it does when a floating
                # hand is put back.
                pos, orn = pb.getBasePositionAndOrientation(self.object, physicsClientId=c)
                speed, spin = pb.getBaseVelocity(self.object, physicsClientId=c)
                pb.resetBasePositionAndOrientation(
                    self.object, tuple(np.array(pos) + self._frame_offset), orn,
                    physicsClientId=c)
                pb.resetBaseVelocity(self.object, tuple(np.array(speed) + self._frame_speed),
                                     spin, physicsClientId=c)
            self._frame_offset, self._frame_speed = np.zeros(3), np.zeros(3)
            self._frame_target, self._frame_moving = np.zeros(3), False
            pb.setGravity(*GRAVITY, physicsClientId=c)
            for body, (position, orientation) in list(self._statics.items()):
                self._put_static(body, position, orientation)
        self.move_hand(HAND_POSITION)
        self.model.reset()
        self.read_joints()

    def palm_to_world(self, point):
        """Return a palm-frame point in world coordinates (current hand pose)."""
        origin, orn = self.palm_pose()
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return tuple(np.array(origin) + rot @ np.array(point))

    def palm_pose(self):
        """Return the world position and quaternion of the palm frame (the hand URDF's base)."""
        if self.palm_link >= 0:
            state = pb.getLinkState(self.hand, self.palm_link, computeForwardKinematics=True,
                                    physicsClientId=self.client)
            return tuple(state[4]), state[5]
        pos, orn = pb.getBasePositionAndOrientation(self.hand, physicsClientId=self.client)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        com_local = pb.getDynamicsInfo(self.hand, -1, physicsClientId=self.client)[3]
        return tuple(np.array(pos) - rot @ np.array(com_local) + self._frame_offset), orn

    # --------------------------------------------------------------- objects
    def remove_object(self):
        """Take the object away (and the stand)."""
        if self.object is not None:
            pb.removeBody(self.object, physicsClientId=self.client)
        self.object, self.object_name = None, ''
        self._put_static(self.stand, STAND_AWAY)

    def load_object(self, name):
        """Load `name` (replacing any object) out of the way; return its spec."""
        spec = objects.lookup(name)
        self.remove_object()
        paths = objects.prepare(name, vhacd, collision=self.collision)
        urdf = paths['urdf'] if self.collision else paths['visual_urdf']
        self.object = pb.loadURDF(urdf, (0, 5, 1), flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                  physicsClientId=self.client)
        if self.rolling_friction != objects.ROLLING_FRICTION:
            pb.changeDynamics(self.object, -1, rollingFriction=self.rolling_friction,
                              physicsClientId=self.client)
        if self.spinning_friction is not None:
            pb.changeDynamics(self.object, -1, spinningFriction=self.spinning_friction,
                              physicsClientId=self.client)
        self.object_name = spec.name
        self._object_meta = paths['meta']
        footprint = min(paths['meta']['extents'][:2])
        self._make_stand(spec.stand or min(0.05, max(STAND_SIZE, 0.7 * footprint)))
        return spec

    def place_object(self, name, randomize=False, seed=0):
        """Put `name` upright on the stand in front of the palm; return the spec.

        randomize: a pose within reach drawn from `seed` (+-1 cm, +-15 deg about the
        vertical); otherwise the nominal pose.
        """
        spec = self.load_object(name)
        rng = random.Random(seed)
        jitter = (0.0, 0.0, 0.0)
        yaw = spec.yaw
        if randomize:
            jitter = (rng.uniform(-0.004, 0.004), rng.uniform(-0.004, 0.004),
                      rng.uniform(-0.006, 0.006))
            yaw += rng.uniform(-0.2, 0.2)
        if spec.place is not None:
            target = [p + j for p, j in zip(spec.place, jitter)]
        else:
            target = [g + o + j for g, o, j in zip(GRASP_CENTRE, spec.offset, jitter)]
            target[0] += GRASP_GAP + self.object_half_depth(yaw)
        self.pose_object_at(self.palm_to_world(target), yaw, anchor=spec.anchor)
        return spec

    @property
    def stand_width(self):
        """Return the stand's width (m)."""
        return self._stand_width

    def set_stand_width(self, width):
        """Give the stand a new width (m): a column 2 mm to 30 cm wide.

        load_object chooses the object's own stand; renders may draw another. Any other
        width, NaN included, raises ValueError and leaves the stand as it was.
        """
        width = float(width)
        if not 0.002 <= width <= 0.3:
            raise ValueError(f'stand width {width!r} m is outside 0.002-0.3 m')
        self._make_stand(width)

    def _make_stand(self, width):
        """(Re)create the stand as a column `width` wide (out of the way)."""
        c = self.client
        if self.stand is not None and abs(width - self._stand_width) < 1e-4:
            return
        if self.stand is not None:
            self._statics.pop(self.stand, None)
            pb.removeBody(self.stand, physicsClientId=c)
        half = (width / 2, width / 2, 0.5)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half,
                                   rgbaColor=(0.35, 0.35, 0.38, 1), physicsClientId=c)
        self.stand = pb.createMultiBody(0, col, vis, physicsClientId=c)
        self._put_static(self.stand, STAND_AWAY)
        self._stand_width = width

    def object_half_depth(self, yaw):
        """Return half the object's extent along world x when turned by `yaw`."""
        lo, hi = self._object_meta['bounds']
        corners = [(x, y) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
        xs = [math.cos(yaw) * x - math.sin(yaw) * y for x, y in corners]
        return (max(xs) - min(xs)) / 2

    def pose_object_at(self, point, yaw, roll=0.0, pitch=0.0, stand=True, anchor=None):
        """Put the object's anchor (default its bounding-box centre) at a world point.

        The object is upright turned by `yaw` (tilted by roll, pitch) on its stand.
        """
        c = self.client
        meta = self._object_meta
        lo, hi = np.array(meta['bounds'][0]), np.array(meta['bounds'][1])
        centre = (lo + hi) / 2 if anchor is None else np.array(anchor)
        orn = pb.getQuaternionFromEuler((roll, pitch, yaw))
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        com = np.array(meta['com'])
        origin = np.array(point) - self._frame_offset - rot @ centre
        # pybullet places the inertial frame (the centre of mass) at the base position.
        pb.resetBasePositionAndOrientation(self.object, tuple(origin + rot @ com), orn,
                                           physicsClientId=c)
        pb.resetBaseVelocity(self.object, (0, 0, 0), (0, 0, 0), physicsClientId=c)
        if stand:
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                for z in (lo[2], hi[2])])
            bottom = float((origin + corners @ rot.T)[:, 2].min())
            stand_xy = (origin + rot @ com)[:2]
            self._put_static(self.stand, np.array((stand_xy[0], stand_xy[1],
                                                   bottom - 0.5 - 0.0005)) + self._frame_offset)

    def object_position(self):
        """Return the object's world centre of mass, or None."""
        if self.object is None:
            return None
        position = pb.getBasePositionAndOrientation(self.object, physicsClientId=self.client)[0]
        return tuple(float(v) for v in np.array(position) + self._frame_offset)

    def drop_stand(self):
        """Move the stand away (the object is then only held by the hand)."""
        self._put_static(self.stand, STAND_AWAY)

    # ----------------------------------------------------------------- camera
    def camera_pose(self):
        """Return the palm camera's world position and rotation matrix (x optical, z up)."""
        state = pb.getLinkState(self.link_body['palm_camera'], self.link_index['palm_camera'],
                                computeForwardKinematics=True, physicsClientId=self.client)
        rot = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]) + self._frame_offset, rot

    def aimed_camera_pose(self, fraction):
        """Return the palm camera's pose, turned towards the object while the hand is open.

        Turned `fraction` of the way (aimed_rotation) while every setpoint is under 0.05
        rad, as a wearer points the palm at what they reach for; else camera_pose().
        """
        eye, rot = self.camera_pose()
        target = self.object_position()
        if target is not None and max(abs(v) for v in self.model.setpoints.values()) < 0.05:
            rot = aimed_rotation(rot, np.array(target) - eye, fraction)
        return eye, rot

    def _camera_matrices(self, width, height, eye, rot):
        """Return pybullet's view and projection matrices of a camera at a world pose."""
        eye = np.array(eye) - self._frame_offset
        forward, up = rot[:, 0], rot[:, 2]
        view = pb.computeViewMatrix(tuple(eye), tuple(eye + forward), tuple(up))
        proj = pb.computeProjectionMatrixFOV(CAMERA_FOV * height / width if width > height
                                             else CAMERA_FOV, width / height, 0.01, 5.0)
        return view, proj

    def render(self, width, height, light=None, eye=None, rot=None):
        """Return the palm camera's RGB image (height x width x 3 uint8).

        light: optional dict of getCameraImage lighting arguments (lightDirection, ...).
        """
        if eye is None:
            eye, rot = self.camera_pose()
        self._last_eye, self._last_rot = eye, rot
        view, proj = self._camera_matrices(width, height, eye, rot)
        kwargs = dict(lightDirection=(-0.4, 0.3, 1.0), shadow=0)
        kwargs.update(light or {})
        _, _, rgba, _, _ = pb.getCameraImage(width, height, view, proj,
                                             renderer=pb.ER_TINY_RENDERER,
                                             flags=pb.ER_NO_SEGMENTATION_MASK,
                                             physicsClientId=self.client, **kwargs)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def object_pixels(self, width, height, eye=None, rot=None):
        """Return how many pixels of a width x height palm-camera frame show the object."""
        if self.object is None:
            return 0
        if eye is None:
            eye, rot = self.camera_pose()
        view, proj = self._camera_matrices(width, height, eye, rot)
        mask = pb.getCameraImage(width, height, view, proj, renderer=pb.ER_TINY_RENDERER,
                                 physicsClientId=self.client)[4]
        return int((np.asarray(mask).reshape(height, width) == self.object).sum())

    def visible_fraction(self, width, height, eye=None, rot=None):
        """Return the fraction of the object's pixels in the frame that the stand leaves.

        The object's pixels with the stand where it is over those with the stand away (the
        stand is put back); 0.0 when the object covers no pixel of the frame at all.
        """
        shown = self.object_pixels(width, height, eye, rot)
        stand = self._statics.get(self.stand)
        self._put_static(self.stand, STAND_AWAY)
        try:
            whole = self.object_pixels(width, height, eye, rot)
        finally:
            if stand is not None:
                self._put_static(self.stand, *stand)
        return shown / whole if whole else 0.0

    def set_colours(self, floor=None, wall=None, obj=None, stand=None, side_wall=None):
        """Recolour the floor, walls, object or stand (rgba tuples)."""
        for body, colour in ((self.floor, floor), (self.wall, wall), (self.object, obj),
                             (self.stand, stand), (self.side_wall, side_wall)):
            if colour is not None and body is not None:
                pb.changeVisualShape(body, -1, rgbaColor=colour, physicsClientId=self.client)

    def set_wall_distance(self, x, y=1.2):
        """Move the background walls to world x and -y."""
        self._put_static(self.wall, (x, 0.0, 1.0))
        self._put_static(self.side_wall, (0.0, -y, 1.0))

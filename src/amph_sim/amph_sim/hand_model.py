"""Geometry of the simulated hand and the generator of urdf/amph_hand.urdf (no pybullet).

Frame of the palm (the URDF base link): origin at the wrist centre, +z along the fingers
(distal), +x out of the palm (palmar, the grasp direction), +y towards the thumb (a right
hand). Every finger flexes by a positive rotation about its joint's +y axis, which swings
the finger from +z towards +x (into the palm).

Segment lengths follow adult hand proportions: Buchholz, Armstrong & Goldstein (1992),
"Anthropometric data for describing the kinematics of the human hand", Ergonomics 35(3),
261-273, Table 1 (segment length / hand length), scaled to a hand length of 0.19 m (about
the 50th percentile adult male). Joint limits are the usual active ranges of motion
(MCP 0-90 deg, PIP 0-110 deg, DIP 0-80 deg; thumb MCP 0-60 deg, IP 0-80 deg; American
Academy of Orthopaedic Surgeons, "Joint Motion: Method of Measuring and Recording", 1965).
Links are solid cylinders of a 3D-printed-part density; masses and inertias follow from
their volumes. Run `python -m amph_sim.hand_model > urdf/amph_hand.urdf` to regenerate.
"""

import math

HAND_LENGTH = 0.19            # m, wrist crease to middle fingertip
DENSITY = 1100.0              # kg/m^3, printed PLA at partial infill (close to tissue)
PALM_SIZE = (0.030, 0.084, 0.088)   # x (thickness), y (breadth), z (length) in m
PALM_MASS = 0.30              # kg: printed palm with six gear motors and the electronics

# Buchholz et al. (1992) ratios of segment length to hand length.
FINGER_RATIOS = {
    'index': (0.463, 0.245, 0.143, 0.097),
    'middle': (0.446, 0.266, 0.170, 0.108),
    'ring': (0.421, 0.244, 0.165, 0.107),
    'little': (0.414, 0.204, 0.117, 0.093),
}
THUMB_RATIOS = (0.251, 0.196, 0.158)        # metacarpal, proximal, distal
FINGER_Y = {'index': 0.029, 'middle': 0.009, 'ring': -0.011, 'little': -0.030}
FINGER_RADIUS = {'index': 0.0095, 'middle': 0.0095, 'ring': 0.009, 'little': 0.008}
THUMB_RADIUS = 0.0105
FINGERS = ('index', 'middle', 'ring', 'little')
PHALANGES = ('proximal', 'intermediate', 'distal')
FINGER_JOINTS = ('mcp', 'pip', 'dip')
FINGER_LIMITS = (math.radians(90), math.radians(110), math.radians(80))
THUMB_LIMITS = (math.radians(60), math.radians(80))
THUMB_ROTATION_LIMIT = 1.6    # rad, matches amph_control's posture limits
# Thumb carpometacarpal joint on the palm and the metacarpal's direction at rotation 0
# (beside the index, in the plane of the palm); the rotation joint turns it about -z
# (opposition swings it in front of the palm).
THUMB_CMC = (0.012, 0.036, 0.030)
THUMB_DIRECTION = (0.15, 1.0, 0.7)
CAMERA_XYZ = (0.017, 0.0, 0.012)
CAMERA_TILT = math.radians(50)   # optical axis tilted from +x towards the fingers
#: pybullet's collision margin round a URDF mesh or convex hull (its URDF importer's
#: gUrdfDefaultCollisionMargin): measured, a finger's hull collides 1 mm out of its cylinder.
URDF_MARGIN = 0.001
#: Rotational inertia of each finger's phalanges (about their centres of mass) relative to
#: solid cylinders ({finger: factor}, masses unchanged; none: all solid cylinders). The
#: cords' torques are explicit in PyBullet's step, stable only for omega * dt < 2
#: (bench_sim.py --cord-modes). Solid cylinders alone put the little finger's cord at
#: 2.35-2.49 at 240 Hz; with the tips' mass (TIP_MASS) and its cord's moment arms scaled to
#: its thickness (tendon.ARM_SCALE) 1.83-1.97, and with {'little': 1.5} 1.63-1.73 (the index
#: 1.30-1.39). The factor is a numerical armature, not a measured inertia (the printed
#: finger's pins, springs, cord and pad, which solid cylinders leave out, add some): it
#: gives the little finger's cord a margin under the explicit limit. {'little': 2.0} alone,
#: without the tips, was measured before: 1.85, spoon and dice 17/20 on seeds 0-19.
INERTIA_SCALE = {'little': 1.5}
#: Give each distal phalanx its rounded tip's mass (the outer half of the tip sphere it
#: collides and is drawn with; a little finger's distal 3.9 -> 5.1 g, its inertia about
#: the DIP joint about doubles). False: solid cylinders only (the URDF before).
TIP_MASS = True


def finger_joint_names(finger):
    """Return the three flexion joints of `finger`, proximal first."""
    return tuple(f'{finger}_{j}' for j in FINGER_JOINTS)


#: Flexion joints on each tendon, proximal first, in MOTOR_NAMES order (minus rotation).
TENDON_JOINTS = {
    'thumb_flex': ('thumb_mcp', 'thumb_ip'),
    'index_flex': finger_joint_names('index'),
    'middle_flex': finger_joint_names('middle'),
    'ring_flex': finger_joint_names('ring'),
    'little_flex': finger_joint_names('little'),
}
ROTATION_JOINT = 'thumb_rotation'
ALL_JOINTS = (ROTATION_JOINT,) + tuple(j for js in TENDON_JOINTS.values() for j in js)


def _normalize(v):
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def matrix_to_rpy(m):
    """Return URDF roll, pitch, yaw of a rotation matrix (rows of tuples), R = Rz Ry Rx."""
    pitch = math.asin(max(-1.0, min(1.0, -m[2][0])))
    if abs(m[2][0]) < 0.999999:
        roll = math.atan2(m[2][1], m[2][2])
        yaw = math.atan2(m[1][0], m[0][0])
    else:
        roll = math.atan2(-m[1][2], m[1][1])
        yaw = 0.0
    return roll, pitch, yaw


def thumb_frame():
    """Rotation (columns x, y, z) of the thumb's frame at rotation 0, in the palm frame.

    z along the metacarpal, x towards the index (the side flexion moves the tip to), y the
    flexion axis.
    """
    z = _normalize(THUMB_DIRECTION)
    towards = (0.3, -1.0, 0.0)
    x = _normalize(tuple(t - _dot(towards, z) * c for t, c in zip(towards, z)))
    y = _cross(z, x)
    return tuple(tuple(col[i] for col in (x, y, z)) for i in range(3))


def camera_frame():
    """Rotation (columns x, y, z) of the camera: x optical axis, z image up (the thumb)."""
    x = (math.cos(CAMERA_TILT), 0.0, math.sin(CAMERA_TILT))
    z = (0.0, 1.0, 0.0)
    y = _cross(z, x)
    return tuple(tuple(col[i] for col in (x, y, z)) for i in range(3))


def cylinder_inertia(radius, length):
    """Return mass, ixx, iyy, izz of a solid cylinder along z (DENSITY)."""
    mass = DENSITY * math.pi * radius ** 2 * length
    ixx = mass * (3 * radius ** 2 + length ** 2) / 12
    return mass, ixx, ixx, mass * radius ** 2 / 2


def _f(v, digits=6):
    return ' '.join(f'{c:.{digits}g}' for c in v)


def _inertial(mass, com, ixx, iyy, izz):
    return (f'    <inertial>\n      <origin xyz="{_f(com)}" rpy="0 0 0"/>\n'
            f'      <mass value="{mass:.6g}"/>\n'
            f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" '
            f'izz="{izz:.6g}"/>\n    </inertial>\n')


def _with_tip(mass, length, ixx, izz, radius):
    """Add a rounded tip's mass to a cylinder link (mass, ixx about its centre, izz).

    The tip sphere (radius `radius`, centred on the cylinder's end) adds its outer half to
    the solid: a hemisphere of DENSITY, centroid 3 r / 8 beyond the end. Returns mass,
    the centre of mass and ixx, iyy, izz about it.
    """
    cap = DENSITY * 2.0 / 3.0 * math.pi * radius ** 3
    z_cyl, z_cap = length / 2, length + 3.0 * radius / 8.0
    total = mass + cap
    z = (mass * z_cyl + cap * z_cap) / total
    # A hemisphere about its own centroid: 83/320 m r^2 across, 2/5 m r^2 along its axis.
    cap_xx = 83.0 / 320.0 * cap * radius ** 2
    across = ixx + mass * (z - z_cyl) ** 2 + cap_xx + cap * (z_cap - z) ** 2
    return total, (0.0, 0.0, z), across, across, izz + 0.4 * cap * radius ** 2


def _cylinder_link(name, radius, length, material, tip=False, pad=0.0, inertia_scale=1.0,
                   tip_mass=False):
    """Return a cylinder link's URDF; its collision cylinder is `pad` wider and longer.

    inertia_scale multiplies the rotational inertia (about the centre of mass), not the mass;
    tip_mass adds the tip's (_with_tip) after that.
    """
    mass, ixx, iyy, izz = cylinder_inertia(radius, length)
    ixx, iyy, izz = (inertia_scale * i for i in (ixx, iyy, izz))
    centre = (0.0, 0.0, length / 2)
    com = centre
    if tip and tip_mass:
        mass, com, ixx, iyy, izz = _with_tip(mass, length, ixx, izz, radius)
    geometry = f'<cylinder radius="{radius:.6g}" length="{length:.6g}"/>'
    collision = (f'<cylinder radius="{radius + pad:.6g}" length="{length + 2 * pad:.6g}"/>'
                 if pad else geometry)
    parts = [f'  <link name="{name}">\n', _inertial(mass, com, ixx, iyy, izz)]
    shapes = [(centre, geometry, collision)]
    if tip:
        sphere = f'<sphere radius="{radius:.6g}"/>'
        shapes.append(((0.0, 0.0, length), sphere, sphere))
    for origin, geom, col in shapes:
        parts.append(f'    <visual>\n      <origin xyz="{_f(origin)}" rpy="0 0 0"/>\n'
                     f'      <geometry>{geom}</geometry>\n'
                     f'      <material name="{material}"/>\n    </visual>\n')
        parts.append(f'    <collision>\n      <origin xyz="{_f(origin)}" rpy="0 0 0"/>\n'
                     f'      <geometry>{col}</geometry>\n    </collision>\n')
    parts.append('  </link>\n')
    return ''.join(parts)


def _joint(name, parent, child, xyz, rpy=(0.0, 0.0, 0.0), axis=(0, 1, 0), upper=None,
           kind='revolute', effort=2.0, velocity=10.0, damping=0.0005):
    text = (f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>\n')
    if kind == 'revolute':
        text += (f'    <axis xyz="{_f(axis)}"/>\n'
                 f'    <limit lower="0" upper="{upper:.6g}" effort="{effort}" '
                 f'velocity="{velocity}"/>\n'
                 f'    <dynamics damping="{damping}" friction="0"/>\n')
    return text + '  </joint>\n'


def finger_lengths(finger):
    """Return the metacarpal and three phalanx lengths (m) of `finger`."""
    return tuple(r * HAND_LENGTH for r in FINGER_RATIOS[finger])


def thumb_lengths():
    """Return the thumb's metacarpal, proximal and distal lengths (m)."""
    return tuple(r * HAND_LENGTH for r in THUMB_RATIOS)


def generate_urdf(cylinder_pad=0.0, inertia_scale=None, tip_mass=None):
    """Return the hand's URDF as a string.

    cylinder_pad: the finger cylinders collide this much wider (radius) and longer (each
    end) than they look; the committed URDF has 0. pybullet collides a URDF cylinder as a
    convex hull of 2 x 32 points with a URDF_MARGIN margin round it, an exact
    (URDF_USE_IMPLICIT_CYLINDER) cylinder with none: padding the exact one by URDF_MARGIN
    gives it the hull's surface (world.World's implicit_cylinders).
    inertia_scale: {finger: factor} instead of INERTIA_SCALE (the committed URDF's).
    tip_mass: the distal phalanges with their tips' mass (None: TIP_MASS).
    """
    out = ['<?xml version="1.0"?>\n',
           '<!-- Generated by `python -m amph_sim.hand_model`; edit that module, not this '
           'file.\n     Tendon-driven prosthetic hand of Esponda & Howard (2018): palm, four '
           'fingers with\n     three flexion joints each, a thumb with an opposition '
           '(rotation) joint and two\n     flexion joints, a palm camera. Segment lengths: '
           'Buchholz, Armstrong & Goldstein\n     (1992) Ergonomics 35(3) 261-273, hand '
           f'length {HAND_LENGTH} m. -->\n',
           '<robot name="amph_hand">\n',
           '  <material name="shell"><color rgba="0.86 0.84 0.80 1"/></material>\n',
           '  <material name="finger"><color rgba="0.30 0.32 0.36 1"/></material>\n',
           '  <material name="lens"><color rgba="0.05 0.05 0.05 1"/></material>\n']
    px, py, pz = PALM_SIZE
    ixx = PALM_MASS * (py ** 2 + pz ** 2) / 12
    iyy = PALM_MASS * (px ** 2 + pz ** 2) / 12
    izz = PALM_MASS * (px ** 2 + py ** 2) / 12
    box = f'<box size="{_f(PALM_SIZE)}"/>'
    centre = (0.0, 0.0, pz / 2)
    out.append('  <link name="palm">\n' + _inertial(PALM_MASS, centre, ixx, iyy, izz)
               + f'    <visual>\n      <origin xyz="{_f(centre)}" rpy="0 0 0"/>\n'
               f'      <geometry>{box}</geometry>\n      <material name="shell"/>\n'
               f'    </visual>\n    <collision>\n      <origin xyz="{_f(centre)}" '
               f'rpy="0 0 0"/>\n      <geometry>{box}</geometry>\n    </collision>\n'
               '  </link>\n')
    scales = INERTIA_SCALE if inertia_scale is None else inertia_scale
    tips = TIP_MASS if tip_mass is None else bool(tip_mass)
    for finger in FINGERS:
        meta, *phalanges = finger_lengths(finger)
        radius = FINGER_RADIUS[finger]
        parent = 'palm'
        origin = (0.004, FINGER_Y[finger], meta)
        for i, (phalanx, length) in enumerate(zip(PHALANGES, phalanges)):
            link = f'{finger}_{phalanx}'
            out.append(_cylinder_link(link, radius, length, 'finger', tip=(i == 2),
                                      pad=cylinder_pad,
                                      inertia_scale=scales.get(finger, 1.0),
                                      tip_mass=tips))
            out.append(_joint(finger_joint_names(finger)[i], parent, link, origin,
                              upper=FINGER_LIMITS[i]))
            parent, origin = link, (0.0, 0.0, length)
    meta, proximal, distal = thumb_lengths()
    frame = thumb_frame()
    axis = tuple(-frame[2][i] for i in range(3))   # palm -z in the thumb frame (R^T col)
    out.append(_cylinder_link('thumb_metacarpal', THUMB_RADIUS, meta, 'finger',
                              pad=cylinder_pad))
    out.append(_joint(ROTATION_JOINT, 'palm', 'thumb_metacarpal', THUMB_CMC,
                      rpy=matrix_to_rpy(frame), axis=axis, upper=THUMB_ROTATION_LIMIT,
                      effort=1.0, damping=0.002))
    out.append(_cylinder_link('thumb_proximal', THUMB_RADIUS, proximal, 'finger',
                              pad=cylinder_pad))
    out.append(_joint('thumb_mcp', 'thumb_metacarpal', 'thumb_proximal', (0, 0, meta),
                      upper=THUMB_LIMITS[0]))
    out.append(_cylinder_link('thumb_distal', THUMB_RADIUS, distal, 'finger', tip=True,
                              pad=cylinder_pad, tip_mass=tips))
    out.append(_joint('thumb_ip', 'thumb_proximal', 'thumb_distal', (0, 0, proximal),
                      upper=THUMB_LIMITS[1]))
    # Camera: x is the optical axis, z the image's up direction (ROS body convention).
    mass, cxx, cyy, czz = cylinder_inertia(0.006, 0.008)
    out.append('  <link name="palm_camera">\n'
               + _inertial(mass, (0, 0, 0), cxx, cyy, czz)
               + '    <visual>\n      <origin xyz="0 0 0" rpy="0 1.5708 0"/>\n'
               '      <geometry><cylinder radius="0.006" length="0.008"/></geometry>\n'
               '      <material name="lens"/>\n    </visual>\n  </link>\n')
    out.append(_joint('palm_camera_joint', 'palm', 'palm_camera', CAMERA_XYZ,
                      rpy=matrix_to_rpy(camera_frame()), kind='fixed'))
    out.append('</robot>\n')
    return ''.join(out)


#: The mount's slides (prismatic joints, world x, y, z) and their carriages' mass (kg).
MOUNT_JOINTS = ('mount_x', 'mount_y', 'mount_z')
CARRIAGE_MASS = 0.001
MOUNT_TRAVEL = 2.0            # m each way


def mount_urdf(hand_text, rpy, z_axis):
    """Return `hand_text` (a hand URDF) on a mount that slides it along world x, y and z.

    The mount is the root link (load it with a fixed base where the hand's home is): three
    prismatic joints in a chain, MOUNT_JOINTS, through two light carriages (CARRIAGE_MASS,
    no collision) to the palm, whose frame is turned by `rpy` (the hand's orientation in
    the world) at every slide position; `z_axis` is world z in that palm frame (the last
    slide's axis is given in the child's frame). The hand's links, joints and inertias are
    the same: it only translates, as grasp trials move it, without 6 floating degrees of
    freedom and a 6-row constraint holding them.
    """
    start = hand_text.index('  <link name="palm">')
    inertia = _inertial(CARRIAGE_MASS, (0.0, 0.0, 0.0), 1e-8, 1e-8, 1e-8)
    parts = [f'  <link name="mount">\n{inertia}  </link>\n']
    for name in ('carriage_x', 'carriage_y'):
        parts.append(f'  <link name="{name}">\n{inertia}  </link>\n')
    chain = (('mount', 'carriage_x', (1, 0, 0), (0.0, 0.0, 0.0)),
             ('carriage_x', 'carriage_y', (0, 1, 0), (0.0, 0.0, 0.0)),
             ('carriage_y', 'palm', tuple(z_axis), tuple(rpy)))
    for joint, (parent, child, axis, turn) in zip(MOUNT_JOINTS, chain):
        parts.append(f'  <joint name="{joint}" type="prismatic">\n'
                     f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
                     f'    <origin xyz="0 0 0" rpy="{_f(turn, 12)}"/>\n'
                     f'    <axis xyz="{_f(axis, 12)}"/>\n'
                     f'    <limit lower="{-MOUNT_TRAVEL}" upper="{MOUNT_TRAVEL}" '
                     'effort="2000" velocity="10"/>\n'
                     '    <dynamics damping="0" friction="0"/>\n  </joint>\n')
    text = hand_text[:start] + ''.join(parts) + hand_text[start:]
    return text.replace('<robot name="amph_hand">', '<robot name="amph_hand_mounted">', 1)


def split_urdf(hand_text):
    """Return `hand_text` (a hand URDF) as one URDF per branch of the palm: {name: text}.

    'palm': the palm and what is fixed to it (the camera); then, in the file's order, each
    finger and the thumb ('index', ..., 'thumb'): a root link, NAME_root, with nothing but
    a negligible inertial, standing where the palm's frame is, and the branch's links and
    joints as they are. Loaded with fixed bases at the palm's pose, the parts are the hand
    held still: with the palm fixed the branches do not move one another (their joint-space
    mass matrix is block-diagonal), so each can be its own multibody (World(base='split')).
    """
    import xml.etree.ElementTree as ET
    robot = ET.fromstring(hand_text)
    links = {link.get('name'): link for link in robot.findall('link')}
    children = {}
    for joint in robot.findall('joint'):
        children.setdefault(joint.find('parent').get('link'), []).append(joint)

    def branch(joint):
        out, todo = [], [joint]
        while todo:
            j = todo.pop(0)
            out.append(j)
            todo[:0] = children.get(j.find('child').get('link'), [])
        return out

    def robot_text(name, elements):
        root = ET.Element('robot', name=f'{robot.get("name")}_{name}')
        root.extend(robot.findall('material'))
        root.extend(elements)
        return ET.tostring(root, encoding='unicode') + '\n'

    fixed = [j for j in children.get('palm', []) if j.get('type') == 'fixed']
    parts = {'palm': robot_text('palm', [links['palm']] + [
        links[j.find('child').get('link')] for j in fixed] + fixed)}
    for joint in children.get('palm', []):
        if joint.get('type') == 'fixed':
            continue
        name = joint.find('child').get('link').split('_')[0]
        root = ET.fromstring(f'<link name="{name}_root">\n'
                             + _inertial(CARRIAGE_MASS, (0.0, 0.0, 0.0), 1e-8, 1e-8, 1e-8)
                             + '  </link>')
        joints = []
        for j in branch(joint):
            j = ET.fromstring(ET.tostring(j))
            if j.find('parent').get('link') == 'palm':
                j.find('parent').set('link', root.get('name'))
            joints.append(j)
        parts[name] = robot_text(name, [root] + [
            links[j.find('child').get('link')] for j in joints] + joints)
    return parts


if __name__ == '__main__':
    print(generate_urdf(), end='')

"""The fingers' collision cylinders: exact (implicit) cylinders padded to the hull's surface."""

import re

import numpy as np
import pybullet as pb
import pytest

from amph_sim import hand_model
from amph_sim.world import hand_urdf_path, World

LINK = 'middle_proximal'


def _cylinders(text, tag):
    """Return (radius, length) of every cylinder inside <tag> elements of a URDF text."""
    blocks = re.findall(rf'<{tag}>(.*?)</{tag}>', text, flags=re.S)
    return [tuple(float(v) for v in m) for b in blocks
            for m in re.findall(r'<cylinder radius="([\d.e-]+)" length="([\d.e-]+)"/>', b)]


def test_pad_widens_and_lengthens_only_the_collision_cylinders():
    plain = hand_model.generate_urdf()
    padded = hand_model.generate_urdf(cylinder_pad=0.001)
    assert _cylinders(padded, 'visual') == _cylinders(plain, 'visual')
    pairs = list(zip(_cylinders(plain, 'collision'), _cylinders(padded, 'collision')))
    assert len(pairs) == 15                      # 4 x 3 finger phalanges, 3 thumb links
    for (r, length), (rp, lp) in pairs:
        assert rp == pytest.approx(r + 0.001, abs=2e-6)
        assert lp == pytest.approx(length + 0.002, abs=2e-6)
    # The fingertip spheres (5, each a visual and a collision shape) stay as they are.
    spheres = re.findall(r'<sphere radius="([\d.e-]+)"/>', padded)
    assert spheres == re.findall(r'<sphere radius="([\d.e-]+)"/>', plain) and len(spheres) == 10


def _surface_distances(world):
    """Distances (m) from probe spheres to the LINK's collision surface: 2 radial, 1 axial."""
    c = world.client
    link = world.link_index[LINK]
    state = pb.getLinkState(world.hand, link, computeForwardKinematics=True,
                            physicsClientId=c)
    pos = np.array(state[4])
    rot = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    probe = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.005,
                                                          physicsClientId=c),
                               basePosition=(0, 5, 5), physicsClientId=c)
    length = hand_model.finger_lengths('middle')[1]
    out = []
    for offset in ((0.03, 0.0, 0.02), (0.0, -0.03, 0.03), (0.0, 0.0, length + 0.01)):
        pb.resetBasePositionAndOrientation(probe, (pos + rot @ np.array(offset)).tolist(),
                                           (0, 0, 0, 1), physicsClientId=c)
        points = pb.getClosestPoints(world.hand, probe, 0.1, linkIndexA=link,
                                     physicsClientId=c)
        out.append(min(p[8] for p in points))
    pb.removeBody(probe, physicsClientId=c)
    return np.array(out)


def test_implicit_cylinders_collide_where_the_hulls_did():
    hull = World(implicit_cylinders=False)
    try:
        assert hull.hand_urdf == hand_urdf_path()        # the committed URDF
        hull_d = _surface_distances(hull)
    finally:
        hull.close()
    exact = World(implicit_cylinders=True)
    try:
        assert exact.hand_urdf != hand_urdf_path()
        exact_d = _surface_distances(exact)
    finally:
        exact.close()
    # The probe's centre is 3 cm from the axis (1 cm past the end): the true cylinder is
    # 9.5 mm in radius, the probe 5 mm; the hull collides URDF_MARGIN (1 mm) outside it.
    true_d = np.array([0.0155, 0.0155, 0.005])
    assert hull_d == pytest.approx(true_d - hand_model.URDF_MARGIN, abs=5e-5)
    assert exact_d == pytest.approx(hull_d, abs=5e-5)


def test_unpadded_implicit_cylinder_would_be_a_millimetre_thinner():
    # What the pad is for: the same flag on the committed URDF collides at the true radius.
    client = pb.connect(pb.DIRECT)
    try:
        hand = pb.loadURDF(hand_urdf_path(), flags=pb.URDF_USE_IMPLICIT_CYLINDER,
                           physicsClientId=client)
        link = [i for i in range(pb.getNumJoints(hand, physicsClientId=client))
                if pb.getJointInfo(hand, i, physicsClientId=client)[12].decode() == LINK][0]
        state = pb.getLinkState(hand, link, computeForwardKinematics=True,
                                physicsClientId=client)
        rot = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        probe = pb.createMultiBody(
            0, pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.005, physicsClientId=client),
            basePosition=(np.array(state[4]) + rot @ np.array((0.03, 0.0, 0.02))).tolist(),
            physicsClientId=client)
        points = pb.getClosestPoints(hand, probe, 0.1, linkIndexA=link,
                                     physicsClientId=client)
        assert min(p[8] for p in points) == pytest.approx(0.0155, abs=5e-5)
    finally:
        pb.disconnect(client)

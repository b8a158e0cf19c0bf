"""The tendon model's optional explicit hinge friction (HandParams.explicit_friction_damping)."""

import pytest

from amph_sim.hand_model import ALL_JOINTS
from amph_sim.tendon import HandParams, TendonHand


def _torques(params, speeds):
    hand = TendonHand(params)
    hand.set_setpoints({'index_flex': 2.0, 'thumb_rotation': 0.5})
    angles = [0.1] * len(ALL_JOINTS)
    return hand.step_lists(ALL_JOINTS, angles, speeds, 1.0 / 240.0)


def test_explicit_friction_is_a_saturating_damper_on_every_joint():
    speeds = [(-1) ** i * 0.5 * i for i in range(len(ALL_JOINTS))]   # 0 .. 7 rad/s
    plain = _torques(HandParams(), speeds)
    b = 1e-4
    rubbed = _torques(HandParams(explicit_friction_damping=b), speeds)
    friction = HandParams().spring.friction
    for v, t0, t1 in zip(speeds, plain, rubbed):
        expected = -max(-friction, min(friction, b * v))
        assert t1 - t0 == pytest.approx(expected, abs=1e-12)
    # Linear below friction / b (10 rad/s here), never beyond the Coulomb friction.
    assert rubbed[3] - plain[3] == pytest.approx(-b * speeds[3])
    fast = _torques(HandParams(explicit_friction_damping=1e-3), speeds)
    assert fast[7] - plain[7] == pytest.approx(friction)          # -3.5 rad/s, saturated


def test_off_by_default():
    speeds = [1.0] * len(ALL_JOINTS)
    assert _torques(HandParams(), speeds) == _torques(
        HandParams(explicit_friction_damping=0.0), speeds)

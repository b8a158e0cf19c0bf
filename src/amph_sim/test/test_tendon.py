"""Tendon and motor model against hand-computed cases (no pybullet)."""

import math

import pytest

from amph_sim.tendon import (Encoder, GearMotor, IN_LB, MotorParams, SpringParams, Tendon,
                             TendonHand, TendonParams)

K_SPRING = 0.42 * IN_LB / (math.pi / 2)      # the paper's 0.42 in-lb spring at 90 degrees


def test_spring_is_the_papers():
    assert SpringParams().stiffness == pytest.approx(0.030211, rel=1e-4)


def test_slack_cord_pulls_nothing():
    tendon = Tendon()
    q = [0.5, 0.4, 0.3]                      # takes up 0.01*0.5+0.008*0.4+0.006*0.3 = 10 mm
    motor = 0.009 / 0.006                    # 9 mm wound: 1 mm slack
    assert tendon.stretch(motor, q) == pytest.approx(-0.001)
    assert tendon.tension(motor, 5.0, q, [0, 0, 0]) == 0.0
    torques = tendon.joint_torques(0.0, q, [0, 0, 0])
    expected = [-K_SPRING * (a + 0.15) for a in q]       # spring only, extending
    assert torques == pytest.approx(expected)


def test_taut_cord_tension_and_torques():
    tendon = Tendon(TendonParams(damping=0.0))
    q = [0.0, 0.0, 0.0]
    tension = tendon.tension(2.0, 0.0, q, q)             # 12 mm wound, nothing taken up
    assert tension == pytest.approx(1000.0 * 0.012)      # 1000 N/m cord
    torques = tendon.joint_torques(tension, q, q)
    assert torques[0] == pytest.approx(0.010 * 12.0 - K_SPRING * 0.15)
    assert torques[2] == pytest.approx(0.006 * 12.0 - K_SPRING * 0.15)


def test_static_equilibrium_against_the_springs():
    tendon = Tendon()
    # By hand, motor at 3 rad: free excursion 0.006*3 + 0.15*(0.010+0.008+0.006) = 21.6 mm;
    # T = 1000*0.0216 / (1 + 1000*(1e-4+6.4e-5+3.6e-5)/k_s); q_j = -0.15 + r_j T / k_s.
    tension = 1000 * 0.0216 / (1 + 1000 * 2.0e-4 / K_SPRING)
    solved, angles = tendon.static_equilibrium(3.0)
    assert solved == pytest.approx(tension, rel=1e-9)
    assert angles == pytest.approx([-0.15 + r * tension / K_SPRING
                                    for r in (0.010, 0.008, 0.006)])
    assert tension == pytest.approx(2.8346, abs=1e-3)
    # And the dynamics settle there: integrate three independent unit-inertia joints.
    q, v = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    dt, inertia = 1e-4, 2e-6
    for _ in range(20000):
        t = tendon.tension(3.0, 0.0, q, v)
        torques = tendon.joint_torques(t, q, v)
        for i in range(3):
            v[i] += dt * (torques[i] - 2e-4 * v[i]) / inertia
            q[i] += dt * v[i]
    assert q == pytest.approx(angles, abs=2e-3)


def test_no_load_speed_is_130_rpm():
    motor = GearMotor(MotorParams(friction_torque=0.0))
    for _ in range(2000):
        motor.step(1.0, 0.0, 1e-3)
    assert motor.speed == pytest.approx(130 * 2 * math.pi / 60, rel=1e-3)
    half = GearMotor(MotorParams(friction_torque=0.0))
    for _ in range(2000):
        half.step(0.5, 0.0, 1e-3)
    assert half.speed == pytest.approx(motor.speed / 2, rel=1e-3)   # duty -> voltage


def test_stall():
    p = MotorParams()
    motor = GearMotor(p)
    for _ in range(500):
        motor.step(1.0, p.stall_torque, 1e-3)     # load equal to the stall torque
    assert motor.speed == 0.0 and motor.angle == 0.0
    # Winding a cord tied to a blocked finger: it stops where the cord's pull stalls it.
    tendon = Tendon(TendonParams(damping=0.0))
    blocked = [0.0, 0.0, 0.0]
    for _ in range(20000):
        tension = tendon.tension(motor.angle, motor.speed, blocked, blocked)
        motor.step(1.0, tension * 0.006, 1e-3)
    stall_tension = (p.stall_torque - p.friction_torque) / 0.006
    assert tendon.tension(motor.angle, 0.0, blocked, blocked) == pytest.approx(
        stall_tension, rel=0.02)
    assert abs(motor.speed) < 1e-3


def test_encoder_quantises():
    enc = Encoder(3000)
    step = 2 * math.pi / 3000
    assert enc.read(10.3 * step) == pytest.approx(10 * step)
    assert enc.read(-2.6 * step) == pytest.approx(-3 * step)


def test_pid_drives_motor_to_setpoint_and_disable_zeroes_duty():
    hand = TendonHand()
    hand.set_setpoints({'thumb_rotation': 1.0})
    joints = {'thumb_rotation': 0.0}
    for name in ('thumb_mcp', 'thumb_ip', 'index_mcp', 'index_pip', 'index_dip',
                 'middle_mcp', 'middle_pip', 'middle_dip', 'ring_mcp', 'ring_pip',
                 'ring_dip', 'little_mcp', 'little_pip', 'little_dip'):
        joints[name] = 0.0
    speeds = dict.fromkeys(joints, 0.0)
    for _ in range(2400):                    # joint held rigidly at the motor (ideal gear)
        joints['thumb_rotation'] = hand.motors['thumb_rotation'].angle
        hand.step(joints, speeds, 1 / 240)
    assert hand.measured['thumb_rotation'] == pytest.approx(1.0, abs=0.01)
    hand.set_enabled(False)
    hand.set_setpoints({'index_flex': 3.0})
    hand.step(joints, speeds, 1 / 240)
    assert all(d == 0.0 for d in hand.duty.values())
    with pytest.raises(ValueError):
        hand.set_setpoints({'index_flex': float('nan')})
    with pytest.raises(ValueError):
        hand.set_setpoints({'wrist': 1.0})


def _free_joints():
    from amph_sim.hand_model import ALL_JOINTS
    return dict.fromkeys(ALL_JOINTS, 0.0)


def test_pids_update_every_pid_divider_steps_and_hold_their_duty_in_between():
    from amph_sim.tendon import HandParams
    hand = TendonHand(HandParams(pid_divider=2))
    joints = _free_joints()
    speeds = dict.fromkeys(joints, 0.0)
    hand.set_setpoints({'index_flex': 2.0})
    duties, angles = [], []
    for _ in range(6):
        hand.step(joints, speeds, 1 / 240)
        duties.append(hand.duty['index_flex'])
        angles.append(hand.motors['index_flex'].angle)
    assert duties[0] == duties[1] and duties[2] == duties[3] and duties[4] == duties[5]
    assert duties[0] > 0.0
    assert angles[0] < angles[1] < angles[2]          # the motor moves at every step


def test_list_and_dict_steps_agree():
    from amph_sim.hand_model import ALL_JOINTS
    a, b = TendonHand(), TendonHand()
    for hand in (a, b):
        hand.set_setpoints({'index_flex': 3.0, 'thumb_rotation': 1.0})
    joints = {n: 0.01 * k for k, n in enumerate(ALL_JOINTS)}
    speeds = {n: -0.02 * k for k, n in enumerate(ALL_JOINTS)}
    for _ in range(50):
        torques = a.step(joints, speeds, 1 / 240)
        listed = b.step_lists(ALL_JOINTS, [joints[n] for n in ALL_JOINTS],
                              [speeds[n] for n in ALL_JOINTS], 1 / 240)
        assert [torques[n] for n in ALL_JOINTS] == pytest.approx(listed)
    assert torques['index_mcp'] > 0.0                   # the cord is taut by now


def test_each_fingers_cord_scales_with_its_thickness_and_keeps_its_grip():
    from amph_sim.tendon import ARM_SCALE, HandParams
    params = HandParams()
    index, little = params.tendon_params('index_flex'), params.tendon_params('little_flex')
    assert ARM_SCALE['little_flex'] == pytest.approx(0.008 / 0.0095)
    assert little.moment_arms == pytest.approx(
        tuple(ARM_SCALE['little_flex'] * r for r in index.moment_arms))
    # The stall torque at the spool pulls the same torque at every joint (arm / spool).
    stall = params.motor.stall_torque
    for r_little, r_index in zip(little.moment_arms, index.moment_arms):
        assert r_little * stall / little.spool_radius == pytest.approx(
            r_index * stall / index.spool_radius)
    # A free finger flexes nearly as far at the same motor angle (the cord 0.71x as stiff in
    # joint terms against the same springs), within 0.05 rad at 3 rad of motor.
    _, q_index = Tendon(index, params.spring).static_equilibrium(3.0)
    _, q_little = Tendon(little, params.spring).static_equilibrium(3.0)
    assert q_little == pytest.approx(q_index, abs=0.05)
    assert all(b < a for a, b in zip(q_index, q_little))
    # The model before: every finger on the index's cord.
    old = HandParams(arm_scale={})
    assert old.tendon_params('little_flex') is old.finger_tendon
    assert params.tendon_params('thumb_flex') is params.thumb_tendon

"""The live hold test waits as a grasp trial waits before it judges."""

from amph_sim import trial


def test_a_hold_is_judged_no_sooner_than_settle_s_after_holding_began(world):
    trial.offer(world, '062_dice', 0, randomize=False)   # open hand: motors at rest
    t0 = world.sim_time
    held, message = trial.check_hold(world)              # nobody said holding: at once
    plain = world.sim_time - t0
    assert not held and message.startswith('dropped')
    trial.offer(world, '062_dice', 0, randomize=False)
    since = world.sim_time - 0.3                         # holding began 0.3 s ago
    t0 = world.sim_time
    trial.check_hold(world, holding_since=since)
    waited = world.sim_time - t0 - plain
    assert trial.SETTLE_S - 0.3 - 0.01 < waited < trial.SETTLE_S - 0.3 + 0.01
    trial.offer(world, '062_dice', 0, randomize=False)
    t0 = world.sim_time
    trial.check_hold(world, holding_since=world.sim_time - 5.0)   # long settled: no wait
    assert abs(world.sim_time - t0 - plain) < 0.01

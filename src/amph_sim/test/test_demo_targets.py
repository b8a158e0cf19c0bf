"""Whom the demo's wearer corrects: the wrong grasp first, then the wearer's preference."""

from amph_sim.demo_session import correction_targets, PAPER_GRASPS


def _rows(executed):
    return [{'object': name, 'desired': grasp, 'executed': executed.get(name, grasp)}
            for name, grasp in PAPER_GRASPS.items()]


def test_all_right_teaches_only_the_preference():
    targets = correction_targets(_rows({}), ('011_banana', 'pinch'))
    assert [t[:2] for t in targets] == [('011_banana', 'pinch')]
    assert targets[0][2].startswith('every grasp was right')


def test_a_wrong_grasp_comes_first_then_the_preference():
    rows = _rows({'011_banana': 'pinch', '031_spoon': 'pinch'})
    targets = correction_targets(rows, ('011_banana', 'pinch'))
    # the new object first, with the paper's grasp; the preference as the fallback
    assert [t[:2] for t in targets] == [('011_banana', 'tripod'), ('011_banana', 'pinch')]
    assert 'wrong' in targets[0][2] and 'prefers pinch' in targets[1][2]


def test_the_first_wrong_object_when_the_new_one_was_right():
    targets = correction_targets(_rows({'062_dice': 'tripod', '013_apple': 'cylindrical'}),
                                 ('011_banana', 'pinch'))
    assert [t[:2] for t in targets] == [('013_apple', 'spherical'), ('011_banana', 'pinch')]


def test_a_preference_equal_to_the_wrong_target_is_tried_once():
    targets = correction_targets(_rows({'062_dice': 'tripod'}), ('062_dice', 'pinch'))
    assert [t[:2] for t in targets] == [('062_dice', 'pinch')]

"""Dataset store: layout, sidecars, refusals, atomic writes and crash safety."""

import json
import os

from amph_common import GRASPS
import numpy as np
import pytest

from amph_perception.vision import dataset as ds
from amph_perception.vision.dataset import DatasetStore, list_examples, load_examples


def _img(value=100):
    img = np.full((30, 40, 3), value, np.uint8)
    img[5:10, 5:10] = (255, 0, 0)
    return img


def test_layout_sidecar_and_order(tmp_path):
    store = DatasetStore(tmp_path)
    a = store.add(_img(10), 'pinch', {'object': '062_dice', 'source': 'gui'})
    b = store.add(_img(20), 'Tripod', {'source': 'nlu'})
    assert os.path.isfile(tmp_path / 'pinch' / f'{a.id}.png')
    side = json.loads((tmp_path / 'pinch' / f'{a.id}.json').read_text())
    assert side['object'] == '062_dice' and side['source'] == 'gui' and side['grasp'] == 'pinch'
    found = store.examples()
    assert [e.id for e in found] == [a.id, b.id] and found[1].grasp == 'tripod'
    images, labels, objects, skipped = load_examples(found)
    assert np.array_equal(images[0], _img(10)) and labels == [GRASPS.index('pinch'), 5]
    assert objects == ['062_dice', ''] and skipped == []


def test_refuses_bad_labels_images_and_overwrites(tmp_path):
    store = DatasetStore(tmp_path)
    with pytest.raises(ValueError, match='refusing label'):
        store.add(_img(), 'fist')
    with pytest.raises(ValueError):
        store.add(np.zeros((30, 40), np.uint8), 'pinch')
    store.add(_img(), 'hook', example_id='x1')
    before = (tmp_path / 'hook' / 'x1.png').read_bytes()
    with pytest.raises(ValueError, match='not overwriting'):
        store.add(_img(200), 'hook', example_id='x1')
    assert (tmp_path / 'hook' / 'x1.png').read_bytes() == before
    with pytest.raises(ValueError, match='invalid example id'):
        store.add(_img(), 'hook', example_id='../x2')
    assert len(store) == 1


def test_crash_mid_write_leaves_no_half_file(tmp_path, monkeypatch):
    store = DatasetStore(tmp_path)
    first = store.add(_img(1), 'lateral')
    real_fsync = os.fsync
    calls = {'n': 0}

    def dying_fsync(fd):
        calls['n'] += 1
        if calls['n'] == 3:  # sidecar written, PNG being written
            raise OSError('simulated power loss')
        return real_fsync(fd)
    monkeypatch.setattr(ds.os, 'fsync', dying_fsync)
    with pytest.raises(OSError, match='power loss'):
        store.add(_img(2), 'lateral')
    monkeypatch.setattr(ds.os, 'fsync', real_fsync)
    names = sorted(os.listdir(tmp_path / 'lateral'))
    assert names == [f'{first.id}.json', f'{first.id}.png']
    assert [e.id for e in list_examples(tmp_path)] == [first.id]


def test_interrupted_after_the_png_is_in_place_keeps_the_sidecar(tmp_path, monkeypatch):
    # SIGINT while the folder is fsynced after the PNG was linked: the example is complete,
    # and its sidecar must stay (without it a restarted recorder stored it a second time).
    store = DatasetStore(tmp_path)
    real_fsync = os.fsync
    calls = {'n': 0}

    def interrupted_fsync(fd):
        calls['n'] += 1
        if calls['n'] == 4:  # sidecar, its folder, the PNG: now the PNG's folder
            raise KeyboardInterrupt
        return real_fsync(fd)
    monkeypatch.setattr(ds.os, 'fsync', interrupted_fsync)
    with pytest.raises(KeyboardInterrupt):
        store.add(_img(3), 'pinch', {'example_stamp_ns': 5, 'image_stamp_ns': 4})
    monkeypatch.setattr(ds.os, 'fsync', real_fsync)
    (example,) = list_examples(tmp_path)
    assert ds.example_key(example.meta) == (5, 4)
    assert store.stored_keys() == {(5, 4)}


def test_left_over_temporaries_are_ignored_and_cleaned(tmp_path):
    store = DatasetStore(tmp_path)
    good = store.add(_img(), 'spherical')
    # What a killed process leaves: a partial temporary PNG and an orphan sidecar.
    (tmp_path / 'spherical' / '.tmp-999-1-half.png').write_bytes(b'\x89PNG\r\n')
    (tmp_path / 'spherical' / 'orphan.json').write_text('{}')
    (tmp_path / 'spherical' / 'broken.png').write_bytes(b'\x89PNG\r\n')
    found = list_examples(tmp_path)
    assert [e.id for e in found] == ['broken', good.id]  # no sidecar: sorts as oldest
    images, labels, _, skipped = load_examples(found)
    assert len(images) == 1 and [s[0] for s in skipped] == ['broken']
    DatasetStore(tmp_path)  # reopening cleans temporaries
    assert not any(n.startswith('.tmp-') for n in os.listdir(tmp_path / 'spherical'))


def test_missing_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match='does not exist'):
        list_examples(tmp_path / 'nope')

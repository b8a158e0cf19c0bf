"""bench/bench_adapt_service.py times real ADAPT calls: a tiny store through the bench's core.

Each call through a running trainer node succeeds, publishes a new version whose output layer
moved away from the six-object model's, and takes a positive time that covers the engine's;
the JSON file holds what the run returned.
"""

import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                'bench'))

from bench_adapt_service import run  # noqa: E402


def test_the_bench_times_adapt_calls_that_change_the_model(tmp_path):
    import torch
    from amph_perception.vision import synthetic
    from amph_perception.vision.dataset import DatasetStore
    torch.set_num_threads(1)
    renders = tmp_path / 'renders'
    synthetic.write_dataset(DatasetStore(renders), 4, 1,
                            ('013_apple', '009_gelatin_box', '062_dice', '011_banana'))
    out = tmp_path / 'adapt_service.json'
    figures = run(str(renders), new_object='011_banana', per_call=2, calls=2, settle_s=0.5,
                  out=str(out))
    assert json.loads(out.read_text()) == json.loads(json.dumps(figures))
    assert set(figures['settings']) == {'prepare', 'no_prepare', 'consolidate'}
    for setting, rows in figures['settings'].items():
        assert [r['call'] for r in rows] == [1, 2]
        assert [r['examples'] for r in rows] == [14, 16]  # 12 six-object examples, 2 a call
        if setting == 'consolidate':  # the first call's consolidation, if it ended, is v0002
            assert rows[0]['version'] == 'v0001-adapt', rows
            assert rows[1]['version'] in ('v0002-adapt', 'v0003-adapt'), rows
        else:
            assert [r['version'] for r in rows] == ['v0001-adapt', 'v0002-adapt']
        for r in rows:
            assert 0 < r['engine_s'] <= r['wall_s'] < 60, r
            assert r['head_moved'] > 1e-4, r
            assert r['rss_mb'] is None or r['rss_mb'] > 0

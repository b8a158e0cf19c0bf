"""`train` and `classify` command-line tools, including bad input."""

import json

from amph_common import GRASPS
import pytest
import torch

from amph_perception import classify_cli, train_cli
from amph_perception.vision import synthetic
from amph_perception.vision.dataset import DatasetStore
from amph_perception.vision.model_io import load_model_file
from amph_perception.vision.preprocess import EXPOSURE_PREPROCESSING, PREPROCESSING

torch.set_num_threads(1)


@pytest.fixture(scope='module')
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp('data')
    synthetic.write_dataset(DatasetStore(root), 8, 5, ('013_apple', '009_gelatin_box',
                                                       '062_dice'))
    return root


def test_train_then_classify_json(dataset, tmp_path, capsys):
    out = tmp_path / 'model.pt'
    rc = train_cli.main(['--data', str(dataset), '--out', str(out), '--epochs', '10',
                         '--threads', '1', '--json'])
    res = json.loads(capsys.readouterr().out)
    assert rc == 0 and res['num_examples'] == 24 and res['n_test'] == 6
    assert set(res['per_class_accuracy']) == set(GRASPS)
    assert sum(map(sum, res['confusion'])) == 6
    assert res['objects'] == ['009_gelatin_box', '013_apple', '062_dice']
    assert load_model_file(out)[1].architecture == 'cnn'
    assert load_model_file(out)[1].preprocessing == PREPROCESSING
    images = sorted(str(p) for p in (dataset / 'pinch').glob('*.png'))[:2]
    rc = classify_cli.main(['--model', str(out), *images, '--json'])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert rc == 0 and [r['image'] for r in rows] == images
    for r in rows:
        assert abs(sum(r['posteriors'].values()) - 1) < 1e-4
        assert r['grasp'] == max(r['posteriors'], key=r['posteriors'].get)
    assert sum(r['grasp'] == 'pinch' for r in rows) >= 1


def test_train_with_the_previous_preprocessing(dataset, tmp_path, capsys):
    out = tmp_path / 'model.safetensors'
    rc = train_cli.main(['--data', str(dataset), '--out', str(out), '--epochs', '3',
                         '--threads', '1', '--preprocessing', EXPOSURE_PREPROCESSING, '--json'])
    assert rc == 0
    capsys.readouterr()
    model, info = load_model_file(out)
    assert info.preprocessing == EXPOSURE_PREPROCESSING
    assert next(model.parameters()).shape[1] == 3       # the 80x60 view only: 3 channels
    image = sorted(str(p) for p in (dataset / 'pinch').glob('*.png'))[0]
    assert classify_cli.main(['--model', str(out), image, '--json']) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)['image'] == image
    assert 'centre' in captured.err and len(captured.err.strip().splitlines()) == 1
    with pytest.raises(SystemExit):
        train_cli.main(['--data', str(dataset), '--out', str(out), '--preprocessing', 'x'])


def test_paper_protocol_text_output(dataset, tmp_path, capsys):
    rc = train_cli.main(['--data', str(dataset), '--out', str(tmp_path / 'm'), '--arch',
                         'paper_mlp', '--epochs', '2', '--folds', '2'])
    text = capsys.readouterr().out
    assert rc == 0 and 'confusion' in text and 'held-out accuracy' in text


@pytest.mark.parametrize('argv,word', [
    (['--data', '/nonexistent', '--out', '/tmp/x.pt'], 'does not exist'),
    (['--data', '{empty}', '--out', '/tmp/x.pt'], 'no readable examples'),
    (['--data', '{empty}', '--out', '/tmp/x.pt', '--threads', '-2'], '--threads must be'),
])
def test_train_bad_input_one_line(argv, word, tmp_path, capsys):
    argv = [a.replace('{empty}', str(tmp_path)) for a in argv]
    assert train_cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert word in err and len(err.splitlines()) == 1


def test_classify_bad_input_one_line(dataset, tmp_path, capsys):
    pickled = tmp_path / 'evil.pt'
    torch.save({'a': torch.zeros(1)}, pickled)
    img = str(next((dataset / 'pinch').glob('*.png')))
    for argv, word in ((['--model', str(pickled), img], 'pickle'),
                       (['--model', str(tmp_path / 'no.pt'), img], 'no such file')):
        assert classify_cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert word in err and len(err.splitlines()) == 1


@pytest.mark.parametrize('init', ['shapes', 'scratch'])
def test_train_init_chooses_where_the_cnn_features_start(init, dataset, tmp_path, capsys):
    out = tmp_path / 'model.safetensors'
    rc = train_cli.main(['--data', str(dataset), '--out', str(out), '--epochs', '1',
                         '--threads', '1', '--init', init, '--json'])
    res = json.loads(capsys.readouterr().out)
    assert rc == 0 and res['features_from'] == init
    assert load_model_file(out)[1].metrics['recipe']['init'] == init


def test_train_init_refuses_the_paper_network(dataset, tmp_path, capsys):
    argv = ['--data', str(dataset), '--out', str(tmp_path / 'm'), '--arch', 'paper_mlp',
            '--init', 'shapes']
    assert train_cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert '--init' in err and len(err.splitlines()) == 1

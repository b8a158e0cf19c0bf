"""Command-line tools: nlu, transcribe, train_dcg (JSON output, bad input)."""

import io
import json

import soundfile

from amph_language import dcg, nlu_cli, train_dcg_cli, transcribe_cli
from amph_language.speech import RATE
from amph_language.synth import synthesise

FIELDS = {'text', 'action', 'grasp', 'failure', 'parse', 'runtime_ms'}


def test_nlu_text_json(capsys):
    assert nlu_cli.main(['--text', 'perform a pinch grasp', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert FIELDS <= set(out)
    assert (out['action'], out['grasp'], out['failure']) == ('grasp', 'pinch', None)
    assert out['parse'] == '(VP (VB perform) (NP (DT a) (JJ pinch) (NN grasp)))'
    assert out['runtime_ms'] > 0


def test_nlu_stdin_json_lines(capsys, monkeypatch):
    lines = ['open hand', 'open the door', '', 'x' * 10000, 'ünïcödé ☃', '!!??..',
             'open a pinch grasp', 'no, a tripod grasp']
    monkeypatch.setattr('sys.stdin', io.StringIO('\n'.join(lines) + '\n'))
    assert nlu_cli.main(['--stdin', '--json']) == 0
    out = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(out) == len(lines)
    assert out[0]['action'] == 'open'
    assert [o['failure'] for o in out[1:7]] == ['parse'] * 5 + ['grounding']
    assert all(o['action'] is None for o in out[1:7])
    assert out[7]['grasp'] == 'tripod' and out[7]['correction'] is True


def test_nlu_bad_arguments(capsys):
    assert nlu_cli.main(['--text', 'stop', '--threshold', '2']) == 2
    assert nlu_cli.main(['--text', 'stop', '--model', '/nonexistent.json']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith('nlu: ') for line in err)


def test_transcribe(tmp_path, capsys):
    wav = tmp_path / 'cmd.wav'
    soundfile.write(wav, synthesise('hand, perform a spherical grasp'), RATE)
    assert transcribe_cli.main([str(wav), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert 'spherical grasp' in out['text'] and out['audio_s'] > 1


def test_transcribe_bad_file(tmp_path, capsys):
    bad = tmp_path / 'bad.wav'
    bad.write_bytes(b'RIFF....garbage')
    assert transcribe_cli.main([str(bad), '--json']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('transcribe: ')


def test_train_dcg(tmp_path, capsys):
    out = tmp_path / 'model.json'
    assert train_dcg_cli.main(['--out', str(out), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['corpus_errors'] == [] and info['sentences'] >= 14
    model = dcg.DcgModel.load(str(out))
    assert dcg.evaluate(model, dcg.load_corpus()) == []
    bad = tmp_path / 'corpus.json'
    bad.write_text('{"sentences": [{"text": "open hand", "parse": "(VP (VB open))"}]}')
    assert train_dcg_cli.main(['--corpus', str(bad), '--out', str(out)]) == 2

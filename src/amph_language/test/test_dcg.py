"""DCG grounding: training from the corpus, inference, corrections, failures."""

import json

import pytest

from amph_language import dcg
from amph_language.grammar import data_path
from amph_language.nlu import Understander
from amph_language.parser import CykParser

PAPER = ['Perform a spherical grasp', 'Perform a cylindrical grasp', 'Perform a hook grasp',
         'Perform a lateral grasp', 'Perform a tripod grasp', 'Perform a pinch grasp',
         'Perform a three finger grasp', 'Perform a two finger grasp', 'Do a spherical grasp',
         'Open hand', 'Close hand', 'Open fingers', 'Close fingers', 'Stop hand']

#: New combinations of known words (none of them is in the corpus).
UNTRAINED = {
    'Do a cylindrical grasp': ('grasp', 'cylindrical'), 'Do a hook grasp': ('grasp', 'hook'),
    'Do a lateral grasp': ('grasp', 'lateral'), 'Do a tripod grasp': ('grasp', 'tripod'),
    'Do a pinch grasp': ('grasp', 'pinch'), 'Do a three finger grasp': ('grasp', 'tripod'),
    'Use a two finger grasp': ('grasp', 'pinch'), 'Open the hand': ('action', 'open'),
    'Close the fingers': ('action', 'close'), 'Stop the hand': ('action', 'stop'),
    'Release the hand': ('action', 'open'), 'Power down hand': ('action', 'power_down'),
}


@pytest.fixture(scope='module')
def parser():
    return CykParser()


@pytest.fixture(scope='module')
def corpus(parser):
    return dcg.load_corpus(parser=parser)


@pytest.fixture(scope='module')
def model():
    return dcg.DcgModel.load()


def test_corpus_holds_the_paper_sentences(corpus):
    texts = {e.text for e in corpus}
    assert set(PAPER) <= texts
    assert {e.text for e in corpus if e.paper} == set(PAPER)
    assert not texts & set(UNTRAINED)
    assert any(e.command() is None for e in corpus)  # negative examples


def test_training_reproduces_a_model_that_passes_the_corpus(corpus, model, parser):
    trained, info = dcg.train(corpus)
    assert info['converged']
    assert dcg.evaluate(trained, corpus) == []
    # the shipped model is what training gives: same command on every corpus sentence
    for entry in corpus:
        a, b = trained.ground(entry.tree), model.ground(entry.tree)
        assert a.command == b.command
        assert a.confidence == pytest.approx(b.confidence, abs=0.02)


def test_untrained_model_fails(corpus):
    empty = dcg.DcgModel({})
    assert len(dcg.evaluate(empty, corpus)) > len(corpus) // 2


def test_untrained_sentences_ground(parser, model):
    for text, command in UNTRAINED.items():
        result = model.ground(parser.parse(text))
        assert result.command == command, text


def test_groundings_of_every_phrase(parser, model):
    result = model.ground(parser.parse('perform a three finger grasp'))
    lines = result.describe()
    assert lines[0].startswith("VP 'perform a three finger grasp' -> grasp:tripod")
    assert any(line.startswith("ADJP 'three finger' -> grasp:tripod") for line in lines)


def test_nonsense_in_grammar_is_a_grounding_failure():
    nlu = Understander()
    for text in ['open a pinch grasp', 'perform the hand', 'stop a tripod grasp',
                 'power down a hook grasp', 'do', 'make fingers', 'use a hand']:
        r = nlu.understand(text)
        assert r.failure == 'grounding' and r.action is None, text
        assert r.parse and 'confidence' in r.failure_reason


def test_corrections():
    nlu = Understander()
    r = nlu.understand('No, a pinch grasp')
    assert (r.action, r.grasp, r.correction) == ('grasp', 'pinch', True)
    r = nlu.understand('not that one, use a tripod grasp')
    assert (r.action, r.grasp, r.correction) == ('grasp', 'tripod', True)
    r = nlu.understand('please perform a hook grasp')
    assert (r.action, r.grasp, r.correction) == ('grasp', 'hook', False)


def test_actions():
    nlu = Understander()
    expect = {'open fingers': 'open', 'close fingers': 'close', 'stop hand': 'stop',
              'power down': 'power_down', 'power down the hand': 'power_down', 'stop': 'stop'}
    for text, action in expect.items():
        r = nlu.understand(text)
        assert (r.action, r.grasp, r.failure) == (action, None, None), text


def test_threshold_turns_a_command_into_a_failure():
    strict = Understander(threshold=0.999)
    r = strict.understand('Perform a spherical grasp')
    assert r.failure == 'grounding' and r.action is None


def test_out_of_grammar_never_acts():
    nlu = Understander()
    for text in ['open the door', 'pass me the salt', 'grasp', 'hand', 'spherical',
                 'perform a grasp grasp', 'no', 'not', 'please', 'a pinch grasp now',
                 'hand open', 'open open', 'stop stop stop', 'x' * 10000, '', '    ',
                 '¿¡ÅÄÖ!?', 'open hand; rm -rf /', 'perform a spherical grasp ' * 50,
                 '\x00\x01\x02', 'PERFORM A SPHERICAL GRASP PLEASE']:
        r = nlu.understand(text)
        assert r.action is None and r.failure in ('parse', 'grounding'), text
        assert r.failure_reason


def test_model_file_is_readable_json():
    with open(data_path('dcg_model.json'), encoding='utf-8') as f:
        data = json.load(f)
    assert data['format'] == dcg.MODEL_FORMAT
    assert 'w=spherical|g=grasp:spherical' in data['weights']
    with pytest.raises(ValueError):
        dcg.DcgModel.from_json({'weights': {}})

"""CYK parser over the Chomsky normal form: the paper's parses, failures, bad input."""

import pytest

from amph_language.grammar import BIN_MARK, Cnf, load_grammar
from amph_language.parser import CykParser, MAX_WORDS, normalise, parse_bracketed, ParseFailure


@pytest.fixture(scope='module')
def parser():
    return CykParser()


def test_paper_parse(parser):
    tree = parser.parse('Perform a spherical grasp')
    assert tree.bracketed() == '(VP (VB perform) (NP (DT a) (JJ spherical) (NN grasp)))'


@pytest.mark.parametrize('text', ['perform a three finger grasp', 'perform a two finger grasp'])
def test_paper_parse_failures_parse_here(parser, text):
    tree = parser.parse(text)
    assert tree.label == 'VP'
    assert '(ADJP (CD ' in tree.bracketed()
    assert tree.words() == tuple(text.split())


def test_bare_commands_and_corrections(parser):
    assert parser.parse('stop').bracketed() == '(VP (VB stop))'
    assert parser.parse('Open hand').bracketed() == '(VP (VB open) (NP (NN hand)))'
    assert parser.parse('power down the hand').bracketed() == \
        '(VP (VB power) (RP down) (NP (DT the) (NN hand)))'
    assert parser.parse('No, a pinch grasp.').bracketed() == \
        '(S (INTJ (UH no)) (NP (DT a) (JJ pinch) (NN grasp)))'
    assert parser.parse('not that one, use a tripod grasp').label == 'S'


def test_cnf_is_binary_or_lexical():
    cnf = Cnf(load_grammar())
    assert cnf.binary and cnf.lexical
    for rule in cnf.binary:
        assert rule.left and rule.right
    for word, rules in cnf.lexical.items():
        assert all(r.right is None and r.left == word for r in rules)
    # the unit rule VP -> VB is gone, folded into lexical rules that remember the chain
    assert any(r.lhs == 'VP' and r.chain == ('VP', 'VB') for r in cnf.lexical['stop'])
    assert any(BIN_MARK in r.lhs for r in cnf.binary)


def test_normalisation(parser):
    assert normalise('  PERFORM,   a   Spherical grasp!!! ') == \
        ['perform', 'a', 'spherical', 'grasp']
    assert normalise('three-finger') == ['three', 'finger']
    assert parser.parse('...Perform -- a THREE-finger grasp?!').words() == \
        ('perform', 'a', 'three', 'finger', 'grasp')


def test_unknown_word_is_named(parser):
    with pytest.raises(ParseFailure) as err:
        parser.parse('perform a wobbly grasp')
    assert err.value.unknown == 'wobbly'
    assert "unknown word 'wobbly'" in str(err.value)


def test_uncovered_span_is_named(parser):
    with pytest.raises(ParseFailure) as err:
        parser.parse('grasp perform')
    assert err.value.unknown is None and err.value.span == (0, 2)
    assert "'grasp perform'" in str(err.value)
    with pytest.raises(ParseFailure) as err:
        parser.parse('a pinch grasp')
    assert 'no rule makes a command' in str(err.value)


@pytest.mark.parametrize('text', ['', '   ', '!!!???...', ',;:'])
def test_empty(parser, text):
    with pytest.raises(ParseFailure, match='empty'):
        parser.parse(text)


def test_non_ascii(parser):
    # accents are folded, foreign letters make an unknown word (not a silent drop)
    assert parser.parse('Pérform a sphérical grasp').label == 'VP'
    with pytest.raises(ParseFailure) as err:
        parser.parse('perform a grаsp')  # Cyrillic a
    assert err.value.unknown == 'grаsp'
    with pytest.raises(ParseFailure):
        parser.parse('打开手')


def test_too_long(parser):
    with pytest.raises(ParseFailure, match='too long'):
        parser.parse('open hand ' * (MAX_WORDS))
    with pytest.raises(ParseFailure, match='unknown word'):
        parser.parse('x' * 10000)


def test_bracketed_round_trip(parser):
    tree = parser.parse('not that one, use a three finger grasp')
    again = parse_bracketed(tree.bracketed())
    assert again.bracketed() == tree.bracketed()
    assert [p.key() for p in again.phrases()] == [p.key() for p in tree.phrases()]

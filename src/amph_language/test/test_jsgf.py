"""The recogniser's JSGF grammar comes from the parser's grammar: they accept the same text."""

import random
import re

from amph_language.grammar import load_grammar
from amph_language.jsgf import make_dictionary, make_jsgf, read_dictionary
from amph_language.parser import CykParser
from amph_language.speech import model_paths


def _rules(jsgf):
    rules = {}
    for name, body in re.findall(r'^(?:public )?<(\w+)> = (.*);$', jsgf, re.M):
        rules[name] = body
    return rules


def _expand(rules, body, rng, depth=0):
    """Random sentence of a JSGF body (sequences, | alternatives, ( ) groups, [ ] options)."""
    tokens = re.findall(r'<\w+>|[()|\[\]]|[a-z]+', body)
    pos = [0]

    def alternatives():
        alts, seq = [], []
        while pos[0] < len(tokens) and tokens[pos[0]] not in (')', ']'):
            tok = tokens[pos[0]]
            pos[0] += 1
            if tok == '|':
                alts.append(seq)
                seq = []
            elif tok in ('(', '['):
                inner = alternatives()
                pos[0] += 1
                seq.append(('opt' if tok == '[' else 'grp', inner))
            else:
                seq.append(('tok', tok))
        alts.append(seq)
        return alts

    def gen(alts):
        out = []
        for kind, val in rng.choice(alts):
            if kind == 'tok':
                out.extend(_expand(rules, rules[val[1:-1]], rng, depth + 1)
                           if val.startswith('<') else [val])
            elif kind == 'grp' or rng.random() < 0.5:
                out.extend(gen(val))
        return out

    return gen(alternatives())


def test_every_sentence_of_the_jsgf_parses():
    grammar = load_grammar()
    parser = CykParser(grammar)
    jsgf = make_jsgf(grammar, keyword='hand')
    _check(jsgf, grammar, parser)
    bare = make_jsgf(grammar, keyword='hand', bare=('stop',))
    assert '| (stop);' in bare
    _check(bare, grammar, parser, one_word={'stop'})


def _check(jsgf, grammar, parser, one_word=None):
    rules = _rules(jsgf)
    assert rules['utterance'].startswith('hand ')
    rng = random.Random(7)
    seen = set()
    for _ in range(400):
        words = _expand(rules, rules['utterance'], rng)
        assert words[0] == 'hand'
        parser.parse(words[1:])  # raises ParseFailure if the recogniser could say more
        if one_word is not None and len(words) == 2:
            assert words[1] in one_word
        seen.update(words)
    assert set(grammar.words()) <= seen | {'hand'}


def test_jsgf_loads_in_pocketsphinx_and_words_have_pronunciations():
    from pocketsphinx import Config, Decoder
    grammar = load_grammar()
    hmm, full = model_paths()
    text = make_dictionary(set(grammar.words()) | {'hand'}, full)
    prons = read_dictionary(full)
    for line in text.splitlines():
        word = re.sub(r'\(\d+\)$', '', line.split()[0])
        assert ' '.join(line.split()[1:]) in prons[word]
    assert {re.sub(r'\(\d+\)$', '', x.split()[0]) for x in text.splitlines()} == \
        set(grammar.words()) | {'hand'}
    import tempfile
    with tempfile.NamedTemporaryFile('w', suffix='.dict') as f:
        f.write(text)
        f.flush()
        decoder = Decoder(Config(hmm=hmm, dict=f.name, lm=None, loglevel='FATAL'))
        decoder.add_jsgf_string('command', make_jsgf(grammar, keyword='hand'))


def test_missing_pronunciation_is_named():
    import pytest
    _hmm, full = model_paths()
    with pytest.raises(ValueError, match='qwxzzy'):
        make_dictionary({'hand', 'qwxzzy'}, full)


def test_voice_heads_restrict_nouns_and_every_sentence_still_parses():
    from amph_language.speech import VOICE_HEADS
    grammar = load_grammar()
    jsgf = make_jsgf(grammar, keyword='hand', bare=('stop',), heads=VOICE_HEADS)
    rules = _rules(jsgf)
    assert '(<ADJP> (grasp | grip))' in rules['NP'] and rules['ADJP'] == '(<CD> (finger))'
    rng = random.Random(11)
    parser = CykParser(grammar)
    for _ in range(400):
        words = _expand(rules, rules['utterance'], rng)[1:]
        parser.parse(words)
        for i, w in enumerate(words[1:], 1):
            if words[i - 1] in grammar.words_of('JJ'):
                assert w in ('grasp', 'grip'), words  # never "a hook one"
            if w == 'one':
                assert words[i - 1] in grammar.words_of('DT'), words
    import pytest
    with pytest.raises(ValueError, match='NP -> DT NN'):
        make_jsgf(grammar, heads={'NP -> DT NN': {1: ('banana',)}})


def test_extra_pronunciations_are_variants(tmp_path):
    from amph_language.grammar import data_path
    _hmm, full = model_paths()
    extra_file = tmp_path / 'extra.txt'
    extra_file.write_text('# comment line\ngrasp G R AA S P\ngrasp G R AE S P\n'
                          'hand HH AA N D\nbanana B AH N AE N AH\n')
    extra = read_dictionary(str(extra_file))
    assert '#' not in extra
    text = make_dictionary({'grasp', 'hand'}, full, extra)
    assert text.splitlines() == ['grasp G R AE S P', 'grasp(2) G R AA S P', 'hand HH AE N D',
                                 'hand(2) HH AA N D']
    # the shipped variants: grammar words, phones of the acoustic model's phone set
    phones = {p for prons in read_dictionary(full).values() for pr in prons for p in pr.split()}
    shipped = read_dictionary(data_path('pronunciations.txt'))
    assert shipped and set(shipped) <= set(load_grammar().words())
    assert all(set(pr.split()) <= phones for prons in shipped.values() for pr in prons)


def test_grasp_corrections_name_a_grasp_and_every_sentence_still_parses():
    import pytest

    from amph_language.jsgf import grasp_corrections
    from amph_language.speech import VOICE_HEADS
    grammar = load_grammar()
    parser = CykParser(grammar)
    plain = make_jsgf(grammar, keyword='hand', heads=VOICE_HEADS)
    jsgf = grasp_corrections(plain)
    rules = _rules(jsgf)
    assert rules['S'] == '(<INTJ> <VP>) | (<INTJ> <NP_grasp>)'
    assert rules['NP'] == _rules(plain)['NP']  # verbs still take the hand or the fingers
    rng = random.Random(13)
    corrections = set()
    for _ in range(600):
        words = _expand(rules, rules['utterance'], rng)[1:]
        parser.parse(words)
        if words[0] in ('no', 'please') and words[1] not in grammar.words_of('VB'):
            assert words[-1] in ('grasp', 'grip'), words  # never "no fingers"
            corrections.add(' '.join(words))
    assert len(corrections) > 20
    for bad in ('no fingers', 'please the hand', 'no that hand'):
        assert bad not in corrections
    with pytest.raises(ValueError, match='no alternative'):
        grasp_corrections(plain, rule='S -> VB NP')
    with pytest.raises(ValueError, match='cannot narrow'):
        grasp_corrections(plain, rule='S -> INTJ VP')


def test_the_recogniser_narrows_corrections_only_when_asked():
    from amph_language.speech import SpeechRecognizer
    assert '<NP_grasp>' not in SpeechRecognizer().jsgf
    narrowed = SpeechRecognizer(grasp_corrections=True)
    assert '(<INTJ> <NP_grasp>)' in narrowed.jsgf and narrowed.grasp_corrections

"""JSGF grammar and pronunciation dictionary of the recogniser, made from the parser's data.

Generated from the parser's grammar and lexicon: one source of truth, so the recogniser
never hears a sentence that the parser cannot parse.

Plain Python, no rclpy, no pocketsphinx.
"""

import re

from amph_language.grammar import load_grammar


def _rule_name(symbol):
    return re.sub(r'[^A-Za-z0-9_]', '_', symbol)


def make_jsgf(grammar=None, keyword='', name='amph', required=True, garbage=(), bare=None,
              heads=None):
    """Return JSGF text whose public rule <utterance> is 'keyword (<VP> | <S>)'.

    Every non-terminal becomes a rule with its alternatives; every part-of-speech tag a rule
    listing its words. The keyword is required (or optional with required=False). With
    `garbage` words, the alternative `<garbage>+` competes with the commands (out-of-grammar
    speech then decodes as garbage instead of being forced onto a command). With `bare`, a
    rule from a start symbol to one part-of-speech tag (VP -> VB: "open", "stop") only
    admits those words (e.g. ('stop',)): one-word commands are what other speech is most
    often forced onto. With `heads` ({'NP -> DT JJ NN': {2: ('grasp', 'grip')}, ...}: a
    rule written as in grammar.cfg, a position in its right-hand side, the words allowed
    there), those positions admit only those words ("a hook one" and "three grip one"
    parse, but nobody says them). The result stays a subset of what the parser accepts.
    """
    grammar = grammar or load_grammar()
    lines = ['#JSGF V1.0;', '', f'grammar {name};', '']
    start = ' | '.join(f'<{_rule_name(s)}>' for s in grammar.start)
    kw = ''
    if keyword:
        kw = f'{keyword.lower()} ' if required else f'[{keyword.lower()}] '
    if garbage:
        lines.append(f'public <utterance> = ({kw}({start})) | (<garbage>+);')
        lines.append('<garbage> = ' + ' | '.join(sorted(set(garbage))) + ';')
    else:
        lines.append(f'public <utterance> = {kw}({start});')
    alternatives = {}
    for rule in grammar.rules:
        if (bare is not None and rule.lhs in grammar.start and len(rule.rhs) == 1
                and rule.rhs[0] in grammar.tags):
            words = [w for w in grammar.words_of(rule.rhs[0]) if w in bare]
            if words:
                alternatives.setdefault(rule.lhs, []).append(' | '.join(words))
            continue
        only = (heads or {}).get(f"{rule.lhs} -> {' '.join(rule.rhs)}", {})
        parts = []
        for i, sym in enumerate(rule.rhs):
            if i in only:
                words = [w for w in grammar.words_of(sym) if w in only[i]]
                if not words:
                    raise ValueError(f'no word of {sym} in {only[i]} ({rule.lhs} -> '
                                     f"{' '.join(rule.rhs)})")
                parts.append('(' + ' | '.join(words) + ')')
            else:
                parts.append(f'<{_rule_name(sym)}>')
        alternatives.setdefault(rule.lhs, []).append(' '.join(parts))
    for lhs, alts in alternatives.items():
        lines.append(f'<{_rule_name(lhs)}> = ' + ' | '.join(f'({a})' for a in alts) + ';')
    for tag in sorted(grammar.tags):
        lines.append(f'<{_rule_name(tag)}> = ' + ' | '.join(grammar.words_of(tag)) + ';')
    return '\n'.join(lines) + '\n'


def _alternatives(body):
    """Split a JSGF rule body '(a) | (b (c | d))' into its top-level alternatives."""
    out, depth, start = [], 0, 0
    for i, ch in enumerate(body):
        depth += ch == '('
        depth -= ch == ')'
        if ch == '|' and depth == 0:
            out.append(body[start:i].strip())
            start = i + 1
    out.append(body[start:].strip())
    return out


def grasp_corrections(jsgf, rule='S -> INTJ NP', heads=('grasp', 'grip')):
    """Return `jsgf` (make_jsgf's text) where `rule`'s noun phrase must name a grasp.

    A correction without a verb ("no, a pinch grasp") corrects a grasp; "no fingers" or
    "please the hand" parse but mean nothing, and the grammar search hears them where "close
    fingers" or "close the hand" was said in noise. The noun phrases of `rule` are narrowed
    to the alternatives of NP whose head is one of `heads` (a new rule <NP_grasp>).
    ValueError when the grammar has no such rule or no such noun phrase.
    """
    lhs, rhs = (part.split() for part in rule.split('->'))
    if len(lhs) != 1 or 'NP' not in rhs:
        raise ValueError(f'cannot narrow the noun phrase of {rule!r}')
    lines = jsgf.splitlines()
    np_at = [i for i, line in enumerate(lines) if line.startswith('<NP> = ')]
    alt = '(' + ' '.join(f'<{_rule_name(s)}>' for s in rhs) + ')'
    rule_at = [i for i, line in enumerate(lines)
               if line.startswith(f'<{_rule_name(lhs[0])}> = ') and alt in line]
    if not np_at or not rule_at:
        raise ValueError(f'no alternative {rule!r} (or no <NP>) in the grammar')
    body = lines[np_at[0]][len('<NP> = '):].rstrip(';')
    heads_text = '(' + ' | '.join(heads) + ')'
    kept = [a for a in _alternatives(body) if a.endswith(heads_text + ')')]
    if not kept:
        raise ValueError(f'no noun phrase of the grammar ends in {heads_text}')
    narrowed = alt.replace('<NP>', '<NP_grasp>')
    lines[rule_at[0]] = lines[rule_at[0]].replace(alt, narrowed, 1)
    lines.insert(np_at[0] + 1, '<NP_grasp> = ' + ' | '.join(kept) + ';')
    return '\n'.join(lines) + '\n'


def read_dictionary(path):
    """Return {word: [phone strings]} of a CMU-style dictionary (variants 'word(2)' merged)."""
    prons = {}
    with open(path, encoding='utf-8', errors='replace') as f:
        for line in f:
            parts = line.split()
            if len(parts) < 2 or parts[0].startswith((';', '#')):
                continue  # comment lines
            word = re.sub(r'\(\d+\)$', '', parts[0]).lower()
            phones = [p for p in parts[1:] if not p.startswith('#')]
            prons.setdefault(word, []).append(' '.join(phones))
    return prons


def make_dictionary(words, full_dictionary, extra=None):
    """Return the dictionary text for `words`, pronunciations taken from `full_dictionary`.

    `extra` ({word: [phone strings]}, e.g. read_dictionary of data/pronunciations.txt) adds
    pronunciation variants after the shipped ones (duplicates are dropped; words not in
    `words` are ignored). Raises ValueError naming the words the shipped dictionary does
    not know.
    """
    prons = read_dictionary(full_dictionary)
    missing = sorted(w for w in words if w.lower() not in prons)
    if missing:
        raise ValueError(f'not in the pronunciation dictionary: {", ".join(missing)}')
    lines = []
    for word in sorted({w.lower() for w in words}):
        variants = list(prons[word])
        for phones in (extra or {}).get(word, []):
            if phones not in variants:
                variants.append(phones)
        for i, phones in enumerate(variants):
            lines.append(f'{word}{"" if i == 0 else f"({i + 1})"} {phones}')
    return '\n'.join(lines) + '\n'

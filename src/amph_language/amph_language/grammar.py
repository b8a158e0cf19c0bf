"""Context-free grammar and part-of-speech lexicon, and their Chomsky normal form.

Plain Python (no rclpy). The grammar (data/grammar.cfg) and the lexicon (data/lexicon.txt) are
the one source of truth of the language: the CYK parser uses their Chomsky normal form and the
speech recogniser's JSGF grammar is generated from them (amph_language.jsgf).
"""

from dataclasses import dataclass, field
import os

#: Marks symbols introduced by binarisation; they are flattened away when building trees.
BIN_MARK = '|'


def data_dir():
    """Return the directory of the package's data files (installed share/ or the source tree)."""
    here = os.path.join(os.path.dirname(os.path.dirname(os.path.realpath(__file__))), 'data')
    if os.path.isdir(here):
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('amph_language'), 'data')
    except Exception:  # noqa: BLE001 - no ament index: fall back to the source layout
        return here


def data_path(name):
    """Return the path of data file `name`."""
    return os.path.join(data_dir(), name)


@dataclass(frozen=True)
class Rule:
    """A rule LHS -> RHS of the original grammar."""

    lhs: str
    rhs: tuple


@dataclass
class Grammar:
    """A context-free grammar over part-of-speech tags plus a lexicon word -> tags."""

    rules: list
    lexicon: dict
    start: tuple
    tags: set = field(default_factory=set)

    def nonterminals(self):
        """Return the set of left-hand sides."""
        return {r.lhs for r in self.rules}

    def words(self):
        """Return the sorted vocabulary."""
        return sorted(self.lexicon)

    def words_of(self, tag):
        """Return the sorted words of part-of-speech `tag`."""
        return sorted(w for w, tags in self.lexicon.items() if tag in tags)


def _strip(line):
    return line.split('#', 1)[0].strip()


def parse_grammar_text(text):
    """Parse grammar.cfg text into (rules, start symbols); ValueError names the bad line."""
    rules, start = [], ()
    for number, raw in enumerate(text.splitlines(), 1):
        line = _strip(raw)
        if not line:
            continue
        if line.startswith('start:'):
            start = tuple(line[len('start:'):].split())
            continue
        if '->' not in line:
            raise ValueError(f'grammar line {number}: expected "LHS -> RHS", got {raw!r}')
        lhs, rhs = line.split('->', 1)
        lhs, rhs = lhs.strip(), tuple(rhs.split())
        if not lhs or not rhs or BIN_MARK in lhs or any(BIN_MARK in s for s in rhs):
            raise ValueError(f'grammar line {number}: bad rule {raw!r}')
        rules.append(Rule(lhs, rhs))
    if not start:
        raise ValueError('grammar: no "start:" line')
    return rules, start


def parse_lexicon_text(text):
    """Parse lexicon.txt text into {word: (tags...)}; ValueError names the bad line."""
    lexicon = {}
    for number, raw in enumerate(text.splitlines(), 1):
        line = _strip(raw)
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2:
            raise ValueError(f'lexicon line {number}: expected "WORD TAG...", got {raw!r}')
        word = parts[0].lower()
        lexicon[word] = tuple(dict.fromkeys(lexicon.get(word, ()) + tuple(parts[1:])))
    return lexicon


def load_grammar(grammar_file=None, lexicon_file=None):
    """Load the grammar and lexicon (defaults: the package's data files)."""
    with open(grammar_file or data_path('grammar.cfg'), encoding='utf-8') as f:
        rules, start = parse_grammar_text(f.read())
    with open(lexicon_file or data_path('lexicon.txt'), encoding='utf-8') as f:
        lexicon = parse_lexicon_text(f.read())
    tags = {t for ts in lexicon.values() for t in ts}
    grammar = Grammar(rules, lexicon, start, tags)
    lhs = grammar.nonterminals()
    for rule in rules:
        for sym in rule.rhs:
            if sym not in lhs and sym not in tags:
                raise ValueError(f'grammar: symbol {sym!r} of {rule.lhs} -> '
                                 f'{" ".join(rule.rhs)} is neither a rule nor a lexicon tag')
    return grammar


@dataclass(frozen=True)
class CnfRule:
    """A rule of the Chomsky normal form.

    Binary: lhs -> left right; lexical: lhs -> word (right is None). `chain` lists the
    original symbols that a removed unit rule stood for, outermost first, ending with the
    symbol whose children are (left, right) or the word; so VP -> 'stop' from VP -> VB,
    VB -> stop has chain ('VP', 'VB').
    """

    lhs: str
    left: str
    right: str
    chain: tuple


class Cnf:
    """Chomsky normal form of a Grammar: binary rules and lexical rules."""

    def __init__(self, grammar):
        """Convert `grammar` (TERM is implicit: terminals live only in the lexicon)."""
        self.grammar = grammar
        # BIN: A -> B C D ... becomes A -> B A|C_D..., A|C_D -> C D
        binary, units = [], []
        for rule in grammar.rules:
            rhs = list(rule.rhs)
            if len(rhs) == 1:
                units.append((rule.lhs, rhs[0]))
                continue
            lhs = rule.lhs
            while len(rhs) > 2:
                new = f'{rule.lhs}{BIN_MARK}{"_".join(rhs[1:])}'
                binary.append((lhs, rhs[0], new))
                lhs, rhs = new, rhs[1:]
            binary.append((lhs, rhs[0], rhs[1]))
        binary = list(dict.fromkeys(binary))
        # UNIT: for every chain A -> B -> ... -> X, copy X's binary and lexical rules to A
        chains = {}
        symbols = grammar.nonterminals() | grammar.tags | {lhs for lhs, _l, _r in binary}
        for sym in symbols:
            chains[sym] = {sym: (sym,)}
            frontier = [(sym, (sym,))]
            while frontier:
                cur, path = frontier.pop(0)
                for a, b in units:
                    if a == cur and b not in chains[sym]:
                        chains[sym][b] = path + (b,)
                        frontier.append((b, path + (b,)))
        self.binary = []
        self.lexical = {}
        for sym, reach in chains.items():
            for target, path in reach.items():
                for lhs, left, right in binary:
                    if lhs == target:
                        self.binary.append(CnfRule(sym, left, right, path))
                for word, tags in grammar.lexicon.items():
                    if target in tags:
                        self.lexical.setdefault(word, []).append(CnfRule(sym, word, None, path))
        self.by_children = {}
        for rule in self.binary:
            self.by_children.setdefault((rule.left, rule.right), []).append(rule)

    def rules_text(self):
        """Return the CNF rules, one per line (for documentation and debugging)."""
        lines = []
        for r in self.binary:
            chain = f'   [{" > ".join(r.chain)}]' if len(r.chain) > 1 else ''
            lines.append(f'{r.lhs} -> {r.left} {r.right}{chain}')
        for word in sorted(self.lexical):
            for r in self.lexical[word]:
                lines.append(f'{r.lhs} -> {word!r}   [{" > ".join(r.chain)}]')
        return '\n'.join(lines)

"""CYK parser over the Chomsky normal form of the command grammar (plain Python, no rclpy).

    parser = CykParser()
    tree = parser.parse('Perform a spherical grasp!')
    tree.bracketed()  # (VP (VB perform) (NP (DT a) (JJ spherical) (NN grasp)))

On failure ParseFailure says why: the unknown word, or the span that no rule covers.
"""

import re
import unicodedata

from amph_language.grammar import BIN_MARK, Cnf, load_grammar

#: Longer utterances are refused before parsing (CYK is cubic in the length).
MAX_WORDS = 40

_TOKEN = re.compile(r"[a-z]+(?:'[a-z]+)?")


class ParseFailure(Exception):
    """The utterance has no parse; str() is a one-line reason for the wearer."""

    def __init__(self, reason, words=(), unknown=None, span=None):
        """Store the reason, the normalised words, the unknown word or the uncovered span."""
        super().__init__(reason)
        self.reason = reason
        self.words = tuple(words)
        self.unknown = unknown
        self.span = span


class Tree:
    """A parse tree node: label, children (Trees) or a word (for part-of-speech leaves)."""

    __slots__ = ('label', 'children', 'word', 'start', 'end')

    def __init__(self, label, children=(), word=None, start=0, end=0):
        """Create a node covering words[start:end]."""
        self.label = label
        self.children = tuple(children)
        self.word = word
        self.start = start
        self.end = end

    def is_leaf(self):
        """Return True for a part-of-speech node over one word."""
        return self.word is not None

    def words(self):
        """Return the words this node covers."""
        if self.word is not None:
            return (self.word,)
        return tuple(w for c in self.children for w in c.words())

    def phrases(self):
        """Return every node, children before their parents (leaves first), root last."""
        out = []
        for child in self.children:
            out.extend(child.phrases())
        out.append(self)
        return out

    def bracketed(self):
        """Return the Penn-style bracketed form."""
        if self.word is not None:
            return f'({self.label} {self.word})'
        return f'({self.label} ' + ' '.join(c.bracketed() for c in self.children) + ')'

    def key(self):
        """Return "LABEL words..." naming this phrase (the corpus uses it)."""
        return f"{self.label} {' '.join(self.words())}"

    def __repr__(self):
        """Return the bracketed form."""
        return self.bracketed()


def parse_bracketed(text):
    """Read a bracketed tree such as "(VP (VB stop))" back into a Tree."""
    tokens = text.replace('(', ' ( ').replace(')', ' ) ').split()
    pos = [0]

    def read():
        if tokens[pos[0]] != '(':
            raise ValueError(f'bad tree {text!r}')
        pos[0] += 1
        label = tokens[pos[0]]
        pos[0] += 1
        if tokens[pos[0]] != '(':
            word = tokens[pos[0]]
            pos[0] += 2
            return Tree(label, word=word)
        children = []
        while tokens[pos[0]] == '(':
            children.append(read())
        pos[0] += 1
        return Tree(label, children)

    try:
        tree = read()
    except IndexError as exc:
        raise ValueError(f'bad tree {text!r}') from exc
    _number(tree, 0)
    return tree


def _number(tree, start):
    tree.start = start
    if tree.word is not None:
        tree.end = start + 1
        return tree.end
    end = start
    for child in tree.children:
        end = _number(child, end)
    tree.end = end
    return end


def normalise(text):
    """Return the lower-case word tokens of `text` (punctuation and accents dropped).

    A token that still holds non-ASCII letters after accent removal is kept, so that it is
    reported as an unknown word instead of being silently dropped.
    """
    if not isinstance(text, str):
        raise TypeError(f'expected text, got {type(text).__name__}')
    decomposed = unicodedata.normalize('NFKD', text)
    stripped = ''.join(c for c in decomposed if not unicodedata.combining(c)).lower()
    words = []
    for chunk in stripped.split():
        ascii_part = ''.join(c if c.isascii() else '\x00' for c in chunk)
        if '\x00' in ascii_part and any(c.isalpha() and not c.isascii() for c in chunk):
            words.append(chunk.strip('.,;:!?"()[]{}'))
            continue
        for token in _TOKEN.findall(ascii_part.replace('-', ' ')):
            words.append(token)
    return words


class CykParser:
    """CYK recogniser + tree builder over a Cnf."""

    def __init__(self, grammar=None):
        """Use `grammar` (default: the package's grammar and lexicon)."""
        self.grammar = grammar or load_grammar()
        self.cnf = Cnf(self.grammar)
        self.start = set(self.grammar.start)

    def parse(self, text):
        """Return the Tree of `text` (a string or a list of words); raise ParseFailure."""
        words = normalise(text) if isinstance(text, str) else list(text)
        if not words:
            raise ParseFailure('empty utterance: nothing to understand', words)
        if len(words) > MAX_WORDS:
            raise ParseFailure(f'utterance too long: {len(words)} words (at most {MAX_WORDS})',
                               words)
        for word in words:
            if word not in self.cnf.lexical:
                shown = word if len(word) <= 40 else word[:37] + '...'
                raise ParseFailure(f'unknown word {shown!r}', words, unknown=word)
        chart = self._chart(words)
        n = len(words)
        for symbol in self.grammar.start:
            if symbol in chart[0][n]:
                return self._build(chart, words, 0, n, symbol)
        span = self._uncovered(chart, words)
        raise ParseFailure(span[2], words, span=span[:2])

    def _chart(self, words):
        n = len(words)
        chart = [[{} for _ in range(n + 1)] for _ in range(n + 1)]
        for i, word in enumerate(words):
            cell = chart[i][i + 1]
            for rule in self.cnf.lexical[word]:
                cell.setdefault(rule.lhs, (rule, None))
        by_children = self.cnf.by_children
        for length in range(2, n + 1):
            for i in range(0, n - length + 1):
                j = i + length
                cell = chart[i][j]
                for k in range(i + 1, j):
                    left, right = chart[i][k], chart[k][j]
                    if not left or not right:
                        continue
                    for a in left:
                        for b in right:
                            for rule in by_children.get((a, b), ()):
                                cell.setdefault(rule.lhs, (rule, k))
        return chart

    def _build(self, chart, words, i, j, symbol):
        rule, k = chart[i][j][symbol]
        if k is None:
            node = Tree(rule.chain[-1], word=words[i], start=i, end=j)
        else:
            kids = []
            for sym, a, b in ((rule.left, i, k), (rule.right, k, j)):
                child = self._build(chart, words, a, b, sym)
                if BIN_MARK in child.label:
                    kids.extend(child.children)
                else:
                    kids.append(child)
            node = Tree(rule.chain[-1], kids, start=i, end=j)
        for outer in reversed(rule.chain[:-1]):
            node = Tree(outer, (node,), start=i, end=j)
        return node

    def _uncovered(self, chart, words):
        """Split the words into the longest constituents, left to right; name the gap."""
        n, i, pieces = len(words), 0, []
        while i < n:
            for j in range(n, i, -1):
                labels = [s for s in chart[i][j] if BIN_MARK not in s]
                if labels:
                    pieces.append((i, j, labels[0]))
                    i = j
                    break
        if len(pieces) == 1:
            i, j, label = pieces[0]
            return (0, n, f"no rule makes a command of {label} '{' '.join(words)}'")
        parts = ' + '.join(f"{label} '{' '.join(words[a:b])}'" for a, b, label in pieces)
        a, b = pieces[0][1] - 1, pieces[1][0] + 1
        return (a, b, f"no rule covers '{' '.join(words[a:b])}' (words {a + 1}-{b}): "
                      f'{parts}')

"""Distributed Correspondence Graph grounding (Howard, Tellex and Roy 2014; the paper's Eq. 1).

Plain Python + NumPy/SciPy, no rclpy. Every phrase (node of the parse tree) gets one binary
correspondence variable phi per candidate grounding gamma. A log-linear factor

    p(phi = True | gamma, lambda, child correspondences) = sigmoid(w . f(gamma, lambda, children))

scores each, where lambda are the phrase's own words (the words of its part-of-speech
children, or its word for a leaf) and its type, and `children` are the true groundings of
the child phrases. Inference runs leaves first; each phrase keeps the groundings whose
correspondence is more probable true than false, and the children's choices condition the
parent. The root's most probable command grounding is the command.

The model (weights over named features) is a readable JSON file; it is trained from an
annotated corpus by L2-regularised maximum likelihood with L-BFGS (scipy.optimize).
"""

from dataclasses import dataclass, field
import json
import math

from amph_common import GRASPS
import numpy as np

from amph_language.parser import parse_bracketed

#: Every candidate grounding as (type, value).
GROUNDINGS = tuple([('grasp', g) for g in GRASPS]
                   + [('action', a) for a in ('open', 'close', 'stop', 'power_down')]
                   + [('object', 'hand'), ('object', 'fingers'),
                      ('modifier', 'correction')])

#: Grounding types that make a command when they are the root's true grounding.
COMMAND_TYPES = ('grasp', 'action')

MODEL_FORMAT = 'amph_language.dcg/1'


def grounding_name(grounding):
    """Return 'type:value'."""
    return f'{grounding[0]}:{grounding[1]}'


def parse_grounding(name):
    """Return (type, value) of 'type:value'; ValueError if it is not a candidate."""
    kind, _, value = str(name).partition(':')
    if (kind, value) not in GROUNDINGS:
        raise ValueError(f'unknown grounding {name!r}')
    return kind, value


def phrase_words(phrase):
    """Return lambda: the phrase's own words (its word, or its part-of-speech children's)."""
    if phrase.is_leaf():
        return (phrase.word,)
    return tuple(c.word for c in phrase.children if c.is_leaf())


def features(phrase, grounding, child_groundings, ungrounded=()):
    """Return the names of the features that fire for (phrase, grounding, children's truths).

    `child_groundings` is the set of groundings that are true for at least one child phrase;
    `ungrounded` the labels of child phrases (not words) that ground to nothing.
    """
    kind, value = grounding
    g = grounding_name(grounding)
    label = phrase.label
    out = [f'bias|g={g}', f'P={label}|g={g}', f'P={label}|t={kind}']
    leaf = 'leaf' if phrase.is_leaf() else 'phrase'
    out.append(f'{leaf}|t={kind}')
    for word in phrase_words(phrase):
        out.append(f'w={word}|g={g}')
        out.append(f'w={word}|t={kind}')
    commands = {c for c in child_groundings if c[0] in COMMAND_TYPES}
    for child in child_groundings:
        c = grounding_name(child)
        out.append(f'c={c}|g={g}')
        if child == grounding:
            out.append(f'c=same|P={label}|t={kind}')
            out.append('c=same')
        elif child[0] == kind:
            out.append(f'c=other_same_type|t={kind}')
    if not child_groundings:
        out.append(f'c=none|P={label}|t={kind}')
    for child_label in ungrounded:
        out.append(f'c=ungrounded_{child_label}|P={label}|t={kind}')
    if len(commands) > 1:
        out.append(f'c=conflict|t={kind}')
        if grounding in commands:
            out.append('c=conflict|in')
    return out


@dataclass
class PhraseGrounding:
    """The inferred correspondences of one phrase."""

    phrase: object
    probabilities: dict
    true: list = field(default_factory=list)

    def describe(self):
        """Return "TYPE 'words' -> type:value p=0.99" entries for the true groundings."""
        words = ' '.join(self.phrase.words())
        if not self.true:
            return [f"{self.phrase.label} '{words}' -> none"]
        return [f"{self.phrase.label} '{words}' -> {grounding_name(g)} "
                f'p={self.probabilities[g]:.2f}' for g in self.true]


@dataclass
class Grounding:
    """The result of grounding one parse tree."""

    phrases: list
    command: tuple = None
    confidence: float = 0.0
    correction: bool = False
    reason: str = ''

    def describe(self):
        """Return the groundings of every phrase, root first."""
        out = []
        for phrase in reversed(self.phrases):
            out.extend(phrase.describe())
        return out


def _sigmoid(x):
    if x >= 0:
        return 1.0 / (1.0 + math.exp(-x))
    z = math.exp(x)
    return z / (1.0 + z)


class DcgModel:
    """Weights of the log-linear factors, inference and training."""

    def __init__(self, weights=None, threshold=0.6, meta=None):
        """Create a model from {feature name: weight}; `threshold` is the root confidence."""
        self.weights = dict(weights or {})
        self.threshold = float(threshold)
        self.meta = dict(meta or {})

    # -- inference ----------------------------------------------------------------------
    def probability(self, phrase, grounding, child_groundings, ungrounded=()):
        """Return p(phi = True | grounding, phrase, children's true groundings)."""
        w = self.weights
        names = features(phrase, grounding, child_groundings, ungrounded)
        return _sigmoid(sum(w.get(f, 0.0) for f in names))

    def ground(self, tree):
        """Infer the correspondences of every phrase of `tree`, leaves first."""
        results = {}
        ordered = []
        for phrase in tree.phrases():
            children, ungrounded = set(), []
            for child in phrase.children:
                children.update(results[id(child)].true)
                if not child.is_leaf() and not results[id(child)].true:
                    ungrounded.append(child.label)
            probs = {g: self.probability(phrase, g, children, ungrounded) for g in GROUNDINGS}
            true = [g for g in GROUNDINGS if probs[g] > 0.5]
            pg = PhraseGrounding(phrase, probs, true)
            results[id(phrase)] = pg
            ordered.append(pg)
        root = ordered[-1]
        result = Grounding(ordered)
        commands = sorted((g for g in GROUNDINGS if g[0] in COMMAND_TYPES),
                          key=lambda g: -root.probabilities[g])
        best = commands[0]
        p_best = root.probabilities[best]
        # confidence: the best command is true and every other command false
        confidence = p_best
        for other in commands[1:]:
            confidence *= 1.0 - root.probabilities[other]
        result.confidence = confidence
        result.correction = any(('modifier', 'correction') in pg.true for pg in ordered)
        if confidence < self.threshold:
            words = ' '.join(tree.words())
            result.reason = (f"no command grounded with confidence >= {self.threshold:.2f} "
                             f"in '{words}' (best {grounding_name(best)} p={confidence:.2f})")
            return result
        result.command = best
        return result

    # -- persistence ----------------------------------------------------------------------
    def to_json(self):
        """Return the model as a JSON-serialisable dict (features sorted by name)."""
        return {'format': MODEL_FORMAT, 'threshold': self.threshold, 'meta': self.meta,
                'groundings': [grounding_name(g) for g in GROUNDINGS],
                'weights': {k: round(v, 6) for k, v in sorted(self.weights.items())}}

    def save(self, path):
        """Write the model to `path` as indented JSON."""
        with open(path, 'w', encoding='utf-8') as f:
            json.dump(self.to_json(), f, indent=1)
            f.write('\n')

    @classmethod
    def from_json(cls, data):
        """Build a model from to_json()'s dict; ValueError if it is not a DCG model."""
        if not isinstance(data, dict) or data.get('format') != MODEL_FORMAT:
            raise ValueError(f'not a DCG model (expected format {MODEL_FORMAT!r})')
        weights = {str(k): float(v) for k, v in data['weights'].items()}
        return cls(weights, data.get('threshold', 0.6), data.get('meta'))

    @classmethod
    def load(cls, path=None):
        """Load a model file (default: the package's data/dcg_model.json)."""
        if path is None:
            from amph_language.grammar import data_path
            path = data_path('dcg_model.json')
        with open(path, encoding='utf-8') as f:
            return cls.from_json(json.load(f))


# -- corpus and training --------------------------------------------------------------------
@dataclass
class CorpusEntry:
    """One annotated sentence: its parse and the true groundings of every phrase."""

    text: str
    tree: object
    truth: dict
    paper: bool = False

    def command(self):
        """Return the root's true command grounding, or None (a negative example)."""
        for g in self.truth.get(self.tree.key(), ()):
            if g[0] in COMMAND_TYPES:
                return g
        return None


def load_corpus(path=None, parser=None):
    """Read corpus.json; check each parse against `parser` when given.

    Each entry: {"text", "parse" (bracketed), "groundings": {"LABEL words": ["type:value"]},
    "paper": bool}. Phrases not listed have no true grounding.
    """
    if path is None:
        from amph_language.grammar import data_path
        path = data_path('corpus.json')
    with open(path, encoding='utf-8') as f:
        data = json.load(f)
    entries = []
    for number, item in enumerate(data['sentences'], 1):
        tree = parse_bracketed(item['parse'])
        keys = {p.key() for p in tree.phrases()}
        truth = {}
        for key, names in item.get('groundings', {}).items():
            if key not in keys:
                raise ValueError(f'corpus sentence {number} ({item["text"]!r}): phrase '
                                 f'{key!r} is not in its parse')
            truth[key] = [parse_grounding(n) for n in names]
        if parser is not None:
            got = parser.parse(item['text']).bracketed()
            if got != tree.bracketed():
                raise ValueError(f'corpus sentence {number} ({item["text"]!r}): the parser '
                                 f'gives {got}, the corpus {tree.bracketed()}')
        entries.append(CorpusEntry(item['text'], tree, truth, bool(item.get('paper'))))
    return entries


def training_examples(corpus):
    """Return (feature lists, labels): one example per phrase x candidate grounding.

    Children's true groundings come from the annotation (teacher forcing), as in DCG training.
    """
    rows, labels = [], []
    for entry in corpus:
        truths = {}
        for phrase in entry.tree.phrases():
            truths[id(phrase)] = set(entry.truth.get(phrase.key(), ()))
        for phrase in entry.tree.phrases():
            children, ungrounded = set(), []
            for child in phrase.children:
                children.update(truths[id(child)])
                if not child.is_leaf() and not truths[id(child)]:
                    ungrounded.append(child.label)
            for g in GROUNDINGS:
                rows.append(features(phrase, g, children, ungrounded))
                labels.append(1.0 if g in truths[id(phrase)] else 0.0)
    return rows, np.array(labels)


def train(corpus, l2=0.1, threshold=0.6, maxiter=500):
    """Fit the weights by L2-regularised maximum likelihood (L-BFGS); return (model, info)."""
    from scipy.optimize import minimize
    from scipy.sparse import csr_matrix

    rows, y = training_examples(corpus)
    names = sorted({f for row in rows for f in row})
    index = {n: i for i, n in enumerate(names)}
    indptr, indices = [0], []
    for row in rows:
        cols = sorted({index[f] for f in row})
        indices.extend(cols)
        indptr.append(len(indices))
    x = csr_matrix((np.ones(len(indices)), indices, indptr), shape=(len(rows), len(names)))
    sign = 2.0 * y - 1.0

    def objective(w):
        margin = sign * (x @ w)
        # -log sigmoid(m) = log(1 + exp(-m)), computed stably
        loss = np.logaddexp(0.0, -margin).sum() + 0.5 * l2 * w @ w
        grad_m = -sign * (1.0 / (1.0 + np.exp(margin)))
        grad = x.T @ grad_m + l2 * w
        return loss, grad

    res = minimize(objective, np.zeros(len(names)), jac=True, method='L-BFGS-B',
                   options={'maxiter': maxiter, 'gtol': 1e-6})
    weights = {n: float(v) for n, v in zip(names, res.x) if abs(v) > 1e-6}
    info = {'examples': int(len(y)), 'positives': int(y.sum()), 'features': len(names),
            'sentences': len(corpus), 'loss': float(res.fun), 'iterations': int(res.nit),
            'converged': bool(res.success), 'l2': l2}
    model = DcgModel(weights, threshold, meta={'trained_on': 'corpus.json', **info})
    return model, info


def evaluate(model, corpus):
    """Return the corpus entries whose root command the model gets wrong, as (entry, got)."""
    wrong = []
    for entry in corpus:
        result = model.ground(entry.tree)
        if result.command != entry.command():
            wrong.append((entry, result.command))
    return wrong

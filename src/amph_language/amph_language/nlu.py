"""Natural-language understanding: CYK parse + DCG grounding -> a hand command (no rclpy).

    nlu = Understander()
    r = nlu.understand('No, a pinch grasp')
    r.action, r.grasp, r.correction   # 'grasp', 'pinch', True

The hand must never do what the wearer did not ask: an utterance outside the grammar is a
"parse" failure and an in-grammar one that grounds to no command with enough confidence is a
"grounding" failure; neither has an action.
"""

from dataclasses import asdict, dataclass, field
import time

from amph_language.dcg import DcgModel
from amph_language.parser import CykParser, ParseFailure

FAILURE_PARSE = 'parse'
FAILURE_GROUNDING = 'grounding'

#: Utterances longer than this (characters) are refused before tokenising.
MAX_CHARS = 2000


@dataclass
class Understanding:
    """What was understood from one utterance (the fields of DESIGN.md's `nlu --json`)."""

    text: str
    action: str = None
    grasp: str = None
    failure: str = None
    parse: str = ''
    runtime_ms: float = 0.0
    correction: bool = False
    confidence: float = 0.0
    failure_reason: str = ''
    groundings: list = field(default_factory=list)

    def ok(self):
        """Return True when a command was understood."""
        return self.action is not None

    def to_dict(self):
        """Return the fields as a JSON-serialisable dict."""
        return asdict(self)


class Understander:
    """Parser + DCG model; thread-compatible (no state between utterances)."""

    def __init__(self, parser=None, model=None, threshold=None):
        """Use the package's grammar and trained model unless given; override the threshold."""
        self.parser = parser or CykParser()
        self.model = model or DcgModel.load()
        if threshold is not None:
            self.model.threshold = float(threshold)

    def understand(self, text):
        """Return the Understanding of `text`; never raises on bad text."""
        t0 = time.perf_counter()
        if not isinstance(text, str):
            text = '' if text is None else str(text)
        result = Understanding(text=text)
        try:
            if len(text) > MAX_CHARS:
                raise ParseFailure(f'utterance too long: {len(text)} characters '
                                   f'(at most {MAX_CHARS})')
            tree = self.parser.parse(text)
        except ParseFailure as exc:
            result.failure = FAILURE_PARSE
            result.failure_reason = str(exc)
            result.runtime_ms = (time.perf_counter() - t0) * 1e3
            return result
        result.parse = tree.bracketed()
        grounding = self.model.ground(tree)
        result.groundings = grounding.describe()
        result.confidence = round(float(grounding.confidence), 4)
        if grounding.command is None:
            result.failure = FAILURE_GROUNDING
            result.failure_reason = grounding.reason
        else:
            kind, value = grounding.command
            if kind == 'grasp':
                result.action, result.grasp = 'grasp', value
                result.correction = grounding.correction
            else:
                result.action = value
        result.runtime_ms = (time.perf_counter() - t0) * 1e3
        return result

"""The speech node publishes no command whose deciding word is unsure, and logs why."""

from amph_common.spinning import ExecutorThread
from amph_common.testing import wait_until
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
import soundfile
from std_msgs.msg import String

from amph_language.speech import (KWS_THRESHOLD, MAX_KEYWORD_SPEECH_S, MAX_LEAD_SPEECH_S,
                                  MAX_RIVAL, MAX_TRAIL_SPEECH_S, MAX_WORD_SPEECH_S, RATE,
                                  read_htk_lattice, RETRY_EMPTY, TAIL_VERIFY,
                                  VERIFY_THRESHOLD)
from amph_language.speech_node import SpeechNode
from amph_language.synth import synthesise


class Log:
    """Stands in for the node's logger: keeps what was logged."""

    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(('info', text))

    def debug(self, text):
        self.lines.append(('debug', text))

    def error(self, text):
        self.lines.append(('error', text))


def open_beside_close(segments):
    """Return a lattice of the path `segments` with "open" beside "close" (posterior 0.4)."""
    segs = [s for s in segments if not s[0].startswith(('<', '['))]
    k = [w for w, _, _ in segs].index('close')
    nodes = [f'I={i}\tt={s / 100:.2f}\tW={w}' for i, (w, s, _) in enumerate(segs)]
    nodes.append(f'I={len(segs)}\tt={(segs[-1][2] + 1) / 100:.2f}\tW=!SENT_END')
    nodes.append(f'I={len(segs) + 1}\tt={segs[k][1] / 100:.2f}\tW=open')
    links = [f'J={i}\tS={i}\tE={i + 1}\tp={0.6 if i == k else 1.0}' for i in range(len(segs))]
    links.append(f'J={len(segs)}\tS={len(segs) + 1}\tE={k + 1}\tp=0.4')
    return read_htk_lattice('\n'.join(nodes + links))


# The node's parameters as people script against them (`ros2 param describe`): name (type) =
# default, then the description (its lines joined by one space), in the order declared.
PARAMETERS = """
source (string) = 'microphone'
    audio source: microphone, files or topic (/speech/audio)
files (string_array) = ['']
    WAV files to recognise when source is "files"
device (string) = ''
    sounddevice input device (name or index); empty = default
keyword (string) = 'hand'
    word that must precede a command; empty = none needed
block_s (double) = 0.1
    microphone block length in seconds
max_rival (double) = 0.15
    a command whose deciding word (grasp type, open/close, stop, power down) has a rival
    command word in the lattice of at least this posterior is not published (logged as "low
    confidence"); <= 0 = no such check
kws_threshold (double) = 1e-35
    confirm the keyword with pocketsphinx's keyphrase search at this threshold (e.g. 1e-30)
    on the keyword's audio before a command is published (logged as "keyword not
    confirmed"); <= 0 = no such check
verify (bool) = True
    utterance verification: publish a command only when its words, force-aligned to the
    utterance, score at least verify_threshold per frame against a phone loop on the same
    audio (logged as "not verified"); false = no such check
verify_threshold (double) = 1.5
    the verification score (log units per 10 ms frame, command words against the phone loop)
    a command needs when verify is true
tail_verify (double) = 3.0
    verification of the audio after the keyword: publish a command only when its words,
    force-aligned to that audio, score at least this much per 10 ms frame against a phone
    loop on it (logged as "not verified"); <= 0 = no such check
lm_rival (double) = 0.0
    open-vocabulary rival: decode the audio after the keyword with pocketsphinx's general
    English LM and publish a command only when its words score at least this much per 10 ms
    frame above the LM's path (logged as "not verified"); <= 0 = no such decode (default: it
    cost right commands, see the package README)
max_lead_speech_s (double) = 0.2
    publish a command only when the utterance holds at most this many seconds of speech
    before the keyword (the wearer addressed the hand first; logged as "keyword not at the
    start"); <= 0 = no such check
max_keyword_speech_s (double) = 0.65
    publish a command only when the keyword's own word segment holds at most this many
    seconds of speech (a spoken "hand" holds about 0.2-0.55 s; more means the search
    stretched it over other words; logged as "keyword not at the start"); <= 0 = no such
    check
max_word_speech_s (double) = 0.18
    publish a command only when none of its words after the keyword (but "no", "please")
    holds more than this many seconds of speech per phone of its pronunciation (logged as
    "word drawn out"); <= 0 = no such check
max_trail_speech_s (double) = 0.5
    publish a command only when the utterance holds at most this many seconds of speech
    after the command's last word (the sentence did not go on; logged as "speech after the
    command"); <= 0 = no such check
retry_empty (integer) = 1
    an utterance in which the search found no path at all is decoded again with this many of
    the retry decoders (what they find is verified like any command); 0 = never
mllr (string) = ''
    the wearer's speaker transform (sphinx MLLR file written by `ros2 run amph_language
    enroll`); empty = none. A missing or malformed file is a one-line error and decoding
    runs unadapted
"""


def expected_parameters():
    """Return [(name, type, default repr, description)] of PARAMETERS."""
    out = []
    for line in PARAMETERS.strip('\n').splitlines():
        if line.startswith('    '):
            name, kind, default, text = out[-1]
            out[-1] = (name, kind, default, f'{text} {line[4:]}' if text else line[4:])
        else:
            head, default = line.split(' = ', 1)
            name, kind = head.split(' (')
            out.append((name, kind.rstrip(')'), default, ''))
    return out


def test_the_parameters_are_declared_with_the_same_defaults_and_descriptions(monkeypatch):
    monkeypatch.setattr(SpeechNode, '_open_microphone', lambda self: None)  # the default
    context = Context()
    rclpy.init(context=context)
    try:
        node = SpeechNode(context=context)
        got = []
        for name in node._parameters:
            if name in ('use_sim_time', 'start_type_description_service'):
                continue   # every node's own
            d = node.describe_parameter(name)
            # nothing but name, type and description: no range, not read-only
            assert d == ParameterDescriptor(name=name, type=d.type,
                                            description=d.description), d
            got.append((name, Parameter.Type(d.type).name.lower(),
                        repr(node.get_parameter(name).value), d.description))
        assert got == expected_parameters()
        # the defaults reach the recogniser as its own defaults
        rec = node.recognizer
        assert (rec.keyword, rec.max_rival, rec.kws_threshold, rec.verify_threshold,
                rec.tail_verify, rec.lm_rival) == ('hand', MAX_RIVAL, KWS_THRESHOLD,
                                                   VERIFY_THRESHOLD, TAIL_VERIFY, None)
        assert (rec.max_lead_speech_s, rec.max_keyword_speech_s, rec.max_word_speech_s,
                rec.max_trail_speech_s) == (MAX_LEAD_SPEECH_S, MAX_KEYWORD_SPEECH_S,
                                            MAX_WORD_SPEECH_S, MAX_TRAIL_SPEECH_S)
        assert rec.retry_empty == RETRY_EMPTY and node.mllr == ''
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_an_unsure_command_gives_no_speech_text_and_a_logged_reason(tmp_path):
    files = []
    for name in ('unsure', 'sure'):
        path = tmp_path / f'{name}.wav'
        soundfile.write(path, synthesise('hand, close the hand', 'en-us', 160), RATE)
        files.append(str(path))
    context = Context()
    rclpy.init(context=context)
    try:
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='files'), Parameter('files', value=files),
            Parameter('max_rival', value=0.15)])
        assert node.recognizer.max_rival == 0.15
        rec, log = node.recognizer, Log()
        node.get_logger = lambda: log
        unsure = {'on': True}
        real_lattice, real_transcribe = rec.lattice, rec.transcribe

        def lattice(decoder=None):
            return open_beside_close(rec.last_seg) if unsure['on'] else real_lattice(decoder)

        def transcribe(audio):
            out = real_transcribe(audio)
            unsure['on'] = False  # the second file's lattice is the real one
            return out
        rec.lattice, rec.transcribe = lattice, transcribe
        probe = Node('speech_probe', context=context)
        got = []
        probe.create_subscription(String, '/speech/text', lambda m: got.append(m.data),
                                  QoSProfile(depth=10))
        # the probe's subscription is matched before anything is decoded or published
        assert wait_until(lambda: node.count_subscribers('/speech/text') >= 1, 30.0)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        executor.add_node(node)  # its timer decodes both files, in order
        spinner = ExecutorThread(executor).start()
        assert wait_until(lambda: node.done, 30.0)
        # the second file's command arrives; the first (published before it) never did
        assert wait_until(lambda: len(got) >= 1, 30.0), log.lines
        assert len(got) == 1 and got[0].startswith('close'), got
        unsure_lines = [t for level, t in log.lines if 'low confidence' in t]
        assert len(unsure_lines) == 1 and "'open'" in unsure_lines[0], log.lines
        assert ('info', unsure_lines[0]) in log.lines
        spinner.stop()
        probe.destroy_node()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_max_rival_zero_turns_the_check_off():
    context = Context()
    rclpy.init(context=context)
    try:
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('max_rival', value=0.0)])
        assert node.recognizer.max_rival is None
        assert node.recognizer.retry_empty == 1   # the default: path-less utterances retried
        node.destroy_node()
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('retry_empty', value=0)])
        assert node.recognizer.retry_empty == 0
        node.destroy_node()
        try:
            node = SpeechNode(context=context, parameter_overrides=[
                Parameter('source', value='topic'), Parameter('retry_empty', value=-1)])
        except ValueError as exc:
            assert 'retry_empty' in str(exc)
        else:
            node.destroy_node()
            raise AssertionError('retry_empty=-1 accepted')
    finally:
        rclpy.shutdown(context=context)


def test_mllr_parameter_loads_a_transform_and_a_bad_file_decodes_unadapted(tmp_path):
    from amph_language.enrollment import Transform
    good = tmp_path / 'wearer.mllr'
    Transform.identity().write(str(good))
    (tmp_path / 'bad.mllr').write_text('1 3 13 0.5')
    context = Context()
    rclpy.init(context=context)
    try:
        for path, loaded in ((str(good), True), (str(tmp_path / 'bad.mllr'), False),
                             (str(tmp_path / 'missing.mllr'), False), ('', False)):
            node = SpeechNode(context=context, parameter_overrides=[
                Parameter('source', value='topic'), Parameter('mllr', value=path)])
            assert (node.recognizer.mllr == str(good)) is loaded, path
            assert node.mllr == (str(good) if loaded else '')
            assert node.recognizer.decoder is not None   # decodes either way
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_nan_threshold_is_refused_not_a_silently_disabled_check():
    context = Context()
    rclpy.init(context=context)
    try:
        for name in ('max_rival', 'kws_threshold', 'verify_threshold', 'tail_verify',
                     'lm_rival', 'max_lead_speech_s', 'max_keyword_speech_s',
                     'max_trail_speech_s', 'max_word_speech_s'):
            try:
                node = SpeechNode(context=context, parameter_overrides=[
                    Parameter('source', value='topic'), Parameter(name, value=float('nan'))])
            except ValueError as exc:
                assert name in str(exc) and 'finite' in str(exc)
            else:
                node.destroy_node()
                raise AssertionError(f'{name}=nan accepted')
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('kws_threshold', value=0.0)])
        assert node.recognizer.kws_threshold is None      # <= 0 still turns it off
        node.destroy_node()
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('verify', value=False),
            Parameter('verify_threshold', value=-3.0)])
        assert node.recognizer.verify_threshold is None   # verify:=false turns it off
        node.destroy_node()
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('verify_threshold', value=-3.0)])
        assert node.recognizer.verify_threshold == -3.0   # negative scores are thresholds
        node.destroy_node()
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic')])
        # the tail of the utterance is verified by default, the LM rival is off
        assert node.recognizer.tail_verify == TAIL_VERIFY and node.recognizer.lm_rival is None
        node.destroy_node()
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('tail_verify', value=0.0),
            Parameter('lm_rival', value=20.0)])
        assert node.recognizer.tail_verify is None and node.recognizer.lm_rival == 20.0
        assert node.recognizer._lm is not None            # built at start: bad options fail
        node.destroy_node()
        # the checks of speech around the command's words: a value sets it, <= 0 is off
        node = SpeechNode(context=context, parameter_overrides=[
            Parameter('source', value='topic'), Parameter('max_lead_speech_s', value=0.3),
            Parameter('max_keyword_speech_s', value=0.0),
            Parameter('max_trail_speech_s', value=0.7),
            Parameter('max_word_speech_s', value=-1.0)])
        rec = node.recognizer
        assert (rec.max_lead_speech_s, rec.max_keyword_speech_s) == (0.3, None)
        assert (rec.max_trail_speech_s, rec.max_word_speech_s) == (0.7, None)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)

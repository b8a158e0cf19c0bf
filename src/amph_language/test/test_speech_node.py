"""The speech node publishes no command whose deciding word is unsure, and logs why."""

import threading

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
import soundfile
from std_msgs.msg import String

from amph_common.testing import wait_until
from amph_language.speech import RATE, read_htk_lattice, TAIL_VERIFY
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
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        assert wait_until(lambda: node.done, 30.0)
        # the second file's command arrives; the first (published before it) never did
        assert wait_until(lambda: len(got) >= 1, 30.0), log.lines
        assert len(got) == 1 and got[0].startswith('close'), got
        unsure_lines = [t for level, t in log.lines if 'low confidence' in t]
        assert len(unsure_lines) == 1 and "'open'" in unsure_lines[0], log.lines
        assert ('info', unsure_lines[0]) in log.lines
        executor.shutdown()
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

"""Speech node: audio -> pocketsphinx (grammar-constrained, keyword first) -> /speech/text.

Audio sources (parameter `source`):
  microphone  sounddevice / PortAudio input at 16 kHz mono (parameter `device`); a clear error
              and exit when PortAudio or the device is absent.
  files       the WAV files of parameter `files` (any rate, mono or stereo), once.
  topic       /speech/audio, std_msgs/Int16MultiArray: 16 kHz mono 16-bit samples in `data`,
              any chunk size (e.g. 1600 samples = 0.1 s), sent in order.
Only utterances that begin with the keyword (parameter `keyword`, default "hand") and that the
grammar covers are published, e.g. "hand, perform a pinch grasp" -> "perform a pinch grasp".
"""

import copy
import math
import queue

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Int16MultiArray, String

from amph_language.speech import (AudioError, KWS_THRESHOLD, load_wav, MAX_KEYWORD_SPEECH_S,
                                  MAX_LEAD_SPEECH_S, MAX_RIVAL, MAX_TRAIL_SPEECH_S,
                                  MAX_WORD_SPEECH_S, RATE, RETRY_EMPTY, SpeechRecognizer,
                                  TAIL_VERIFY, VERIFY_THRESHOLD)

# How the node hands a parameter to SpeechRecognizer (as the option of the same name).
AS_GIVEN = 'as given'
OFF_AT_ZERO = 'a finite number; <= 0 -> None (the check is off)'
OFF_WITHOUT_VERIFY = 'a finite number; None when verify is false'
WHOLE_NUMBER = 'a whole number >= 0'

# The node's parameters, in the order declared (a public interface: `ros2 param describe`):
# (name, default, how SpeechRecognizer gets it (None: the node's own), description; its lines
# are joined with one space).
PARAMETERS = (
    ('source', 'microphone', None, '''
        audio source: microphone, files or topic (/speech/audio)'''),
    ('files', [''], None, '''
        WAV files to recognise when source is "files"'''),
    ('device', '', None, '''
        sounddevice input device (name or index); empty = default'''),
    ('keyword', 'hand', AS_GIVEN, '''
        word that must precede a command; empty = none needed'''),
    ('block_s', 0.1, None, '''
        microphone block length in seconds'''),
    ('max_rival', MAX_RIVAL, OFF_AT_ZERO, '''
        a command whose deciding word (grasp type, open/close, stop, power down) has a rival
        command word in the lattice of at least this posterior is not published (logged as
        "low confidence"); <= 0 = no such check'''),
    ('kws_threshold', KWS_THRESHOLD or 0.0, OFF_AT_ZERO, '''
        confirm the keyword with pocketsphinx's keyphrase search at this threshold (e.g.
        1e-30) on the keyword's audio before a command is published (logged as "keyword not
        confirmed"); <= 0 = no such check'''),
    ('verify', VERIFY_THRESHOLD is not None, None, '''
        utterance verification: publish a command only when its words, force-aligned to the
        utterance, score at least verify_threshold per frame against a phone loop on the same
        audio (logged as "not verified"); false = no such check'''),
    ('verify_threshold', float(VERIFY_THRESHOLD or 0.0), OFF_WITHOUT_VERIFY, '''
        the verification score (log units per 10 ms frame, command words against the phone
        loop) a command needs when verify is true'''),
    ('tail_verify', float(TAIL_VERIFY or 0.0), OFF_AT_ZERO, '''
        verification of the audio after the keyword: publish a command only when its words,
        force-aligned to that audio, score at least this much per 10 ms frame against a phone
        loop on it (logged as "not verified"); <= 0 = no such check'''),
    ('lm_rival', 0.0, OFF_AT_ZERO, '''
        open-vocabulary rival: decode the audio after the keyword with pocketsphinx's general
        English LM and publish a command only when its words score at least this much per 10
        ms frame above the LM's path (logged as "not verified"); <= 0 = no such decode
        (default: it cost right commands, see the package README)'''),
    ('max_lead_speech_s', float(MAX_LEAD_SPEECH_S or 0.0), OFF_AT_ZERO, '''
        publish a command only when the utterance holds at most this many seconds of speech
        before the keyword (the wearer addressed the hand first; logged as "keyword not at the
        start"); <= 0 = no such check'''),
    ('max_keyword_speech_s', float(MAX_KEYWORD_SPEECH_S or 0.0), OFF_AT_ZERO, '''
        publish a command only when the keyword's own word segment holds at most this many
        seconds of speech (a spoken "hand" holds about 0.2-0.55 s; more means the search
        stretched it over other words; logged as "keyword not at the start"); <= 0 = no such
        check'''),
    ('max_word_speech_s', float(MAX_WORD_SPEECH_S or 0.0), OFF_AT_ZERO, '''
        publish a command only when none of its words after the keyword (but "no", "please")
        holds more than this many seconds of speech per phone of its pronunciation (logged as
        "word drawn out"); <= 0 = no such check'''),
    ('max_trail_speech_s', float(MAX_TRAIL_SPEECH_S or 0.0), OFF_AT_ZERO, '''
        publish a command only when the utterance holds at most this many seconds of speech
        after the command's last word (the sentence did not go on; logged as "speech after the
        command"); <= 0 = no such check'''),
    ('retry_empty', int(RETRY_EMPTY), WHOLE_NUMBER, '''
        an utterance in which the search found no path at all is decoded again with this many
        of the retry decoders (what they find is verified like any command); 0 = never'''),
    ('mllr', '', None, '''
        the wearer's speaker transform (sphinx MLLR file written by `ros2 run amph_language
        enroll`); empty = none. A missing or malformed file is a one-line error and decoding
        runs unadapted'''),
)


class SpeechNode(Node):
    """Publishes recognised commands on /speech/text."""

    def __init__(self, **kwargs):
        """Declare parameters, build the recogniser and open the audio source."""
        super().__init__('speech', **kwargs)
        for name, default, _, description in PARAMETERS:   # each node its own default list
            self.declare_parameter(name, copy.copy(default), ParameterDescriptor(
                description=' '.join(description.split())))
        self.source = self.get_parameter('source').value
        if self.source not in ('microphone', 'files', 'topic'):
            raise ValueError(f'parameter source must be microphone, files or topic, '
                             f'not {self.source!r}')
        to_recognizer = {AS_GIVEN: lambda name: self.get_parameter(name).value,
                         OFF_AT_ZERO: self._check_threshold,
                         OFF_WITHOUT_VERIFY: self._verify_threshold,
                         WHOLE_NUMBER: self._retry_empty}
        options = {name: to_recognizer[how](name) for name, _, how, _ in PARAMETERS if how}
        mllr = str(self.get_parameter('mllr').value or '')
        self.mllr = ''
        if mllr:
            from amph_language.enrollment import TransformError
            try:
                self.recognizer = SpeechRecognizer(mllr=mllr, **options)
                self.mllr = self.recognizer.mllr
            except TransformError as exc:
                self.get_logger().error(f'{exc}; decoding without a speaker transform')
        if not self.mllr:
            self.recognizer = SpeechRecognizer(**options)
        qos = QoSProfile(depth=10)
        self.text_pub = self.create_publisher(String, '/speech/text', qos)
        self._audio = queue.Queue()
        self._stream = None
        self.done = False
        if self.source == 'topic':
            # decoding runs in the callback: keep 10 s of 0.1 s chunks queued meanwhile, so a
            # sender faster than real time (or a burst after a network hiccup) loses no audio
            self.create_subscription(Int16MultiArray, '/speech/audio', self._on_audio,
                                     QoSProfile(depth=100))
        elif self.source == 'files':
            files = [f for f in self.get_parameter('files').value if f]
            if not files:
                raise ValueError('parameter files is empty (source is "files")')
            self._files = files
            self._timer = self.create_timer(0.01, self._run_files)
        else:
            self._open_microphone()
            self._timer = self.create_timer(0.05, self._drain)
        self.get_logger().info(f'listening ({self.source}'
                               + (f', speaker transform {self.mllr}' if self.mllr else '')
                               + '); say '
                               f'"{self.recognizer.keyword or ""} <command>"'.replace('  ', ' '))

    def _finite_parameter(self, name, off):
        """Return a float parameter; NaN or infinity (`off` says what turns the check off).

        Either would switch a safety check off without saying so: refused in one line.
        """
        value = float(self.get_parameter(name).value)
        if not math.isfinite(value):
            raise ValueError(f'parameter {name} must be a finite number ({off} turns its '
                             f'check off), not {value}')
        return value

    def _check_threshold(self, name):
        """Return a safety check's threshold parameter, None when <= 0 (the check is off)."""
        value = self._finite_parameter(name, '<= 0')
        return value if value > 0 else None

    def _verify_threshold(self, name):
        """Return the verification threshold (any finite score), None when verify is false."""
        value = self._finite_parameter(name, 'verify:=false')
        return value if self.get_parameter('verify').value else None

    def _retry_empty(self, name):
        """Return the retry_empty parameter (a whole number >= 0)."""
        value = self.get_parameter(name).value
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f'parameter {name} must be a whole number >= 0 (0 = never '
                             f'retry a path-less utterance), not {value!r}')
        return value

    def _open_microphone(self):
        try:
            import sounddevice
        except OSError as exc:
            raise RuntimeError(f'no microphone input: {exc} (install PortAudio, e.g. '
                               f'apt install libportaudio2)') from exc
        device = self.get_parameter('device').value
        device = int(device) if str(device).isdigit() else (device or None)
        block = max(160, int(float(self.get_parameter('block_s').value) * RATE))

        def callback(indata, _frames, _time, _status):
            self._audio.put(indata[:, 0].copy())

        try:
            self._stream = sounddevice.InputStream(samplerate=RATE, channels=1, dtype='int16',
                                                   blocksize=block, device=device,
                                                   callback=callback)
            self._stream.start()
        except Exception as exc:  # noqa: BLE001 - PortAudio raises several kinds
            raise RuntimeError(f'cannot open microphone {device or "(default)"}: {exc}') \
                from exc

    def _publish(self, results):
        for r in results:
            if r.accepted:
                self.text_pub.publish(String(data=r.text))
                self.get_logger().info(f'heard {r.text!r} ({r.decode_s * 1e3:.0f} ms for '
                                       f'{r.audio_s:.1f} s)')
            elif r.reason.startswith(('low confidence', 'not verified', 'keyword not at',
                                      'speech before', 'speech after', 'word drawn out')):
                self.get_logger().info(f'not acted on {r.heard!r}: {r.reason}')
            elif r.heard or r.reason:
                self.get_logger().debug(f'ignored {r.heard!r}: {r.reason}')

    def _on_audio(self, msg):
        import numpy as np
        samples = np.asarray(msg.data, dtype=np.int16)
        if samples.size:
            self._publish(self.recognizer.stream(samples))

    def _drain(self):
        import numpy as np
        chunks = []
        while True:
            try:
                chunks.append(self._audio.get_nowait())
            except queue.Empty:
                break
        if chunks:
            self._publish(self.recognizer.stream(np.concatenate(chunks)))

    def _run_files(self):
        self._timer.cancel()
        for path in self._files:
            try:
                audio = load_wav(path)
            except AudioError as exc:
                self.get_logger().error(str(exc))
                continue
            self._publish(self.recognizer.transcribe(audio))
        self.done = True

    def destroy_node(self):
        """Close the microphone stream."""
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
        super().destroy_node()


def main(args=None):
    """Run the node until shut down (or, for files, until they are recognised)."""
    from rclpy.exceptions import ParameterException
    rclpy.init(args=args)
    try:
        node = SpeechNode()
    except (RuntimeError, ValueError, OSError, ParameterException) as exc:  # wrong -p type
        print(f'speech_node: {exc}')
        rclpy.try_shutdown()
        return 1
    try:
        while rclpy.ok() and not (node.source == 'files' and node.done):
            rclpy.spin_once(node, timeout_sec=0.1)
        if node.source == 'files':
            for _ in range(10):  # let the last publications leave
                rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    main()

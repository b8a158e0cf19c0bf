"""Language nodes in one process: text and synthesised audio in, commands and labels out.

Text -> NLU node -> /nlu/result, /hand/command, /grasp/label; audio on /speech/audio ->
speech node -> /speech/text -> NLU node -> command.
"""

import threading
import time

from amph_common.spinning import ExecutorThread
from amph_common.testing import wait_until
from amph_language.nlu_node import NluNode
from amph_language.speech_node import SpeechNode
from amph_language.synth import synthesise
from amph_msgs.msg import GraspLabel, HandCommand, Understanding
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from std_msgs.msg import Int16MultiArray, String


class Probe(Node):
    """Publishes text and audio; records what the language nodes publish."""

    def __init__(self, context):
        super().__init__('language_probe', context=context)
        qos = QoSProfile(depth=10)
        self.lock = threading.Lock()
        self.got = {'result': [], 'command': [], 'label': [], 'speech': []}
        self.text_pub = self.create_publisher(String, '/nlu/text', qos)
        self.audio_pub = self.create_publisher(Int16MultiArray, '/speech/audio', qos)
        for key, kind, topic in (('result', Understanding, '/nlu/result'),
                                 ('command', HandCommand, '/hand/command'),
                                 ('label', GraspLabel, '/grasp/label'),
                                 ('speech', String, '/speech/text')):
            self.create_subscription(kind, topic, self._store(key), qos)

    def _store(self, key):
        def callback(msg):
            with self.lock:
                self.got[key].append(msg)
        return callback

    def count(self, key):
        with self.lock:
            return len(self.got[key])


def wait_for(condition, timeout=15.0):
    return wait_until(condition, timeout, period=0.01)


@pytest.fixture(scope='module')
def system():
    context = Context()
    rclpy.init(context=context)
    nlu = NluNode(context=context)
    speech = SpeechNode(context=context, parameter_overrides=[
        Parameter('source', value='topic')])
    probe = Probe(context)
    executor = MultiThreadedExecutor(num_threads=3, context=context)
    for node in (nlu, speech, probe):
        executor.add_node(node)
    spinner = ExecutorThread(executor).start()
    assert wait_for(lambda: probe.text_pub.get_subscription_count() >= 1
                    and probe.count('result') == 0
                    and nlu.count_subscribers('/hand/command') >= 1)
    yield probe
    spinner.stop()
    for node in (nlu, speech, probe):
        node.destroy_node()
    rclpy.shutdown(context=context)


def say(probe, text):
    n = probe.count('result')
    probe.text_pub.publish(String(data=text))
    assert wait_for(lambda: probe.count('result') > n), text
    return probe.got['result'][-1]


def test_grasp_command_and_label(system):
    probe = system
    labels = probe.count('label')
    result = say(probe, 'Perform a three finger grasp')
    assert (result.action, result.grasp, result.failure) == ('grasp', 'tripod', '')
    assert result.parse.startswith('(VP (VB perform)') and result.groundings
    assert 0.6 <= result.confidence <= 1.0 and result.runtime_ms > 0
    assert wait_for(lambda: probe.count('label') > labels)
    cmd, label = probe.got['command'][-1], probe.got['label'][-1]
    assert (cmd.action, cmd.grasp, cmd.source) == (HandCommand.GRASP, 'tripod', 'nlu')
    assert (label.grasp, label.source, label.correction) == ('tripod', 'nlu', False)
    assert label.header.stamp.sec == 0 and label.header.stamp.nanosec == 0


def test_correction_relabels(system):
    probe = system
    labels = probe.count('label')
    result = say(probe, 'no, a pinch grasp')
    assert result.correction and result.grasp == 'pinch'
    assert wait_for(lambda: probe.count('label') > labels)
    assert probe.got['label'][-1].correction is True


def test_actions(system):
    probe = system
    for text, code in (('open fingers', HandCommand.OPEN), ('stop hand', HandCommand.STOP),
                       ('power down the hand', HandCommand.POWER_DOWN)):
        n = probe.count('command')
        say(probe, text)
        assert wait_for(lambda: probe.count('command') > n)
        assert probe.got['command'][-1].action == code, text


def test_failures_never_command(system):
    probe = system
    before_cmd, before_label = probe.count('command'), probe.count('label')
    for text, kind in (('open the door', 'parse'), ('', 'parse'), ('x' * 10000, 'parse'),
                       ('ça va? ☃', 'parse'), ('open a pinch grasp', 'grounding')):
        result = say(probe, text)
        assert result.failure == kind and result.action == '' and result.failure_reason
    time.sleep(0.3)
    assert probe.count('command') == before_cmd and probe.count('label') == before_label


def test_speech_from_topic_commands_the_hand(system):
    probe = system
    n_speech, n_cmd = probe.count('speech'), probe.count('command')
    audio = synthesise('hand, perform a spherical grasp', 'en-us', 160, pad_s=1.0)
    audio = np.concatenate([audio, np.zeros(16000, np.int16)])
    for i in range(0, audio.size, 1600):
        probe.audio_pub.publish(Int16MultiArray(data=audio[i:i + 1600].tolist()))
        time.sleep(0.002)
    assert wait_for(lambda: probe.count('speech') > n_speech, timeout=30)
    assert 'spherical' in probe.got['speech'][-1].data
    assert wait_for(lambda: probe.count('command') > n_cmd)
    assert probe.got['command'][-1].grasp == 'spherical'


def test_speech_node_without_microphone_says_why():
    context = Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(RuntimeError, match='microphone'):
            SpeechNode(context=context)  # PortAudio absent here (or no input device)
        with pytest.raises(ValueError, match='source'):
            SpeechNode(context=context, parameter_overrides=[
                Parameter('source', value='telepathy')])
    finally:
        rclpy.shutdown(context=context)

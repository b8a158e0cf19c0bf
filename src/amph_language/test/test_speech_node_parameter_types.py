"""speech_node: a parameter of the wrong type is one line and exit status 1."""

from amph_language import speech_node


def test_a_string_for_a_double_is_one_line(capsys):
    code = speech_node.main(['speech_node', '--ros-args', '-p', 'source:=topic',
                             '-p', 'kws_threshold:=abc'])
    printed = capsys.readouterr()
    text = (printed.out + printed.err).strip()
    assert code == 1                        # was an InvalidParameterTypeException traceback
    assert text.startswith("speech_node: Trying to set parameter 'kws_threshold'")
    assert '\n' not in text

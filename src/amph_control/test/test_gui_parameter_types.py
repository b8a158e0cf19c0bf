"""gui: a parameter of the wrong type is one line and exit status 1."""

import os

os.environ['QT_QPA_PLATFORM'] = 'offscreen'   # before a QApplication exists

from amph_control import gui_node  # noqa: E402


def test_a_string_for_a_bool_is_one_line(capsys):
    code = gui_node.main(['gui', '--ros-args', '-p', 'fullscreen:=abc'])
    printed = capsys.readouterr()
    assert code == 1                        # was an InvalidParameterTypeException traceback
    assert printed.err.strip().startswith("gui: Trying to set parameter 'fullscreen'")
    assert '\n' not in printed.err.strip()

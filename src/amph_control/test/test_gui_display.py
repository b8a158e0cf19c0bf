"""Without a screen the GUI node says why in one line instead of Qt aborting the process."""

import os
import subprocess
import sys

from amph_control.gui_node import display_error
import pytest


@pytest.mark.parametrize('environ, words', [
    ({}, 'DISPLAY and WAYLAND_DISPLAY are unset'),
    ({'QT_QPA_PLATFORM': 'xcb'}, 'DISPLAY is unset'),
    ({'QT_QPA_PLATFORM': 'wayland', 'DISPLAY': ':0'}, 'WAYLAND_DISPLAY is unset'),
])
def test_missing_display_is_named(environ, words):
    problem = display_error(environ, 'linux')
    assert words in problem and 'offscreen' in problem and '\n' not in problem


@pytest.mark.parametrize('environ', [
    {'DISPLAY': ':0'}, {'WAYLAND_DISPLAY': 'wayland-0'},
    {'QT_QPA_PLATFORM': 'offscreen'}, {'QT_QPA_PLATFORM': 'eglfs'},
    {'QT_QPA_PLATFORM': 'linuxfb:fb=/dev/fb0'},
])
def test_usable_platforms_pass(environ):
    assert display_error(environ, 'linux') is None


def test_node_exits_with_one_line_when_no_display():
    env = {k: v for k, v in os.environ.items()
           if k not in ('DISPLAY', 'WAYLAND_DISPLAY', 'QT_QPA_PLATFORM')}
    done = subprocess.run([sys.executable, '-c', 'import sys; from amph_control.gui_node '
                           'import main; sys.exit(main())'],
                          env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('gui: no display'), done.stderr

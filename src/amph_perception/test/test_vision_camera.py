"""Frame sources: video files (looping or not), folders, absent devices."""

import cv2
import numpy as np
import pytest

from amph_perception.vision.camera import FrameSource, source_kind


def test_video_file_loops_or_ends(tmp_path):
    path = str(tmp_path / 'clip.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 10, (64, 48))
    for i in range(4):
        writer.write(np.full((48, 64, 3), 60 * i, np.uint8))
    writer.release()
    src = FrameSource(path, loop=True)
    src.open()
    values = [int(src.read()[0, 0, 0]) for _ in range(6)]
    assert values[4] == values[0] and abs(values[3] - 180) < 8 and src.read().shape == (48, 64, 3)
    once = FrameSource(path, loop=False)
    once.open()
    for _ in range(4):
        once.read()
    with pytest.raises(EOFError):
        once.read()


def test_absent_sources_raise_oserror(tmp_path):
    assert source_kind('0') == 'device' and source_kind('/dev/video3') == 'device'
    assert source_kind(str(tmp_path)) == 'folder' and source_kind('x.mp4') == 'file'
    for source in ('/dev/video_amph_absent', str(tmp_path / 'none.mp4'), str(tmp_path)):
        src = FrameSource(source)
        with pytest.raises(OSError):
            src.open()
        assert not src.is_open
        with pytest.raises(OSError):
            src.read()


def test_an_absent_device_is_one_line_without_opencv_warnings(capfd):
    level = cv2.utils.logging.getLogLevel()
    for source in ('97', '/dev/video_amph_absent'):
        with pytest.raises(OSError) as err:
            FrameSource(source).open()
        assert str(err.value) == f'cannot open camera source {source}'
    out, printed = capfd.readouterr()
    assert 'WARN' not in printed and "can't open camera" not in printed, printed
    assert cv2.utils.logging.getLogLevel() == level    # OpenCV's own level is restored

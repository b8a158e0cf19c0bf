"""Frame sources over OpenCV: a camera device (index or V4L2 path), a video file, or a folder."""

import contextlib
import os

import cv2

from amph_perception.vision.preprocess import check_rgb, load_image

IMAGE_EXTENSIONS = ('.png', '.jpg', '.jpeg', '.bmp', '.ppm', '.tif', '.tiff')


def source_kind(source):
    """Classify a source string: 'device', 'folder' or 'file'."""
    text = str(source).strip()
    if text.isdigit() or text.startswith('/dev/'):
        return 'device'
    if os.path.isdir(text):
        return 'folder'
    return 'file'


@contextlib.contextmanager
def opencv_errors_only():
    """Silence OpenCV's own warnings (its backends' "can't open camera by index") meanwhile.

    An absent camera is retried every few seconds; each try printed two OpenCV WARN lines
    beside the node's one-line error.
    """
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(min(level, logging.LOG_LEVEL_ERROR))
    try:
        yield
    finally:
        logging.setLogLevel(level)


class FrameSource:
    """Read RGB frames from a device, a video file or a folder of images.

    open() and read() raise OSError with a one-line reason; the caller reconnects.
    """

    def __init__(self, source, loop=True, width=0, height=0):
        """Describe the source; nothing is opened yet."""
        self.source = str(source).strip()
        self.kind = source_kind(self.source)
        self.loop = bool(loop)
        self.width = int(width)
        self.height = int(height)
        self._cap = None
        self._files = []
        self._pos = 0

    @property
    def is_open(self):
        """Return True when frames can be read."""
        return self._cap is not None or bool(self._files)

    def open(self):
        """Open the source; OSError when it is absent or unusable."""
        self.close()
        if self.kind == 'folder':
            files = sorted(os.path.join(self.source, f) for f in os.listdir(self.source)
                           if f.lower().endswith(IMAGE_EXTENSIONS) and not f.startswith('.'))
            if not files:
                raise OSError(f'no images in folder {self.source}')
            self._files, self._pos = files, 0
            return
        if self.kind == 'file' and not os.path.isfile(self.source):
            raise OSError(f'video file {self.source} does not exist')
        target = int(self.source) if self.source.isdigit() else self.source
        with opencv_errors_only():
            cap = cv2.VideoCapture(target)
        if not cap.isOpened():
            cap.release()
            raise OSError(f'cannot open camera source {self.source}')
        if self.width > 0:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        if self.height > 0:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        self._cap = cap

    def read(self):
        """Return the next RGB frame; OSError when the source is lost, EOFError at the end."""
        if self._files:
            if self._pos >= len(self._files):
                if not self.loop:
                    raise EOFError(f'end of folder {self.source}')
                self._pos = 0
            path = self._files[self._pos]
            self._pos += 1
            try:
                return load_image(path)
            except ValueError as exc:
                raise OSError(str(exc)) from None
        if self._cap is None:
            raise OSError(f'camera source {self.source} is not open')
        ok, bgr = self._cap.read()
        if not ok and self.kind == 'file' and self.loop:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, bgr = self._cap.read()
        if not ok or bgr is None:
            if self.kind == 'file' and not self.loop:
                raise EOFError(f'end of video {self.source}')
            raise OSError(f'lost camera source {self.source} (no frame)')
        if bgr.ndim == 2:
            bgr = cv2.cvtColor(bgr, cv2.COLOR_GRAY2BGR)
        return check_rgb(cv2.cvtColor(bgr[:, :, :3], cv2.COLOR_BGR2RGB))

    def close(self):
        """Release the device or file."""
        if self._cap is not None:
            self._cap.release()
        self._cap = None
        self._files = []

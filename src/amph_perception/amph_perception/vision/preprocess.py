"""Image conversion and the single preprocessing path used in training and inference.

The current path, "exposure-1-centre": the frame is first brought to 160x120 (FRAME_WIDTH x
FRAME_HEIGHT); the 80x60 full view is its area-resize and the centre 80x60 of the frame, at
full resolution, follows as three more channels (6, 60, 80), so a small object in the middle
(the dice) keeps twice the pixels. Both views are scaled to 0..1 and auto-exposed with the
full view's gain (one gain so its centre-weighted mean brightness reaches EXPOSURE_TARGET, as
a camera's automatic exposure does; limited to EXPOSURE_GAIN, highlights saturate), then
normalised (MEAN, STD). The paper's MLP reads only the first three channels (the full view).

Each model file names the preprocessing it was trained with and is run with it: the one
before, "exposure-1", is the full view alone (resize to 80x60, auto-exposure, 3 channels);
files from before auto-exposure name none and are run with LEGACY_PREPROCESSING (no
auto-exposure), so they still give the answers they gave.
"""

import os

import cv2
import numpy as np

#: Network input size (width, height), as in the paper: 80x60 RGB.
WIDTH = 80
HEIGHT = 60
#: Normalisation applied after scaling to 0..1.
MEAN = 0.5
STD = 0.25
#: The preprocessing of model files that name none (written before auto-exposure).
LEGACY_PREPROCESSING = 'fixed-0'
#: The 80x60 view auto-exposed, 3 channels (the default before the centre view).
EXPOSURE_PREPROCESSING = 'exposure-1'
#: Full view plus the native-resolution centre of a 160x120 frame, 6 channels.
CENTRE_PREPROCESSING = 'exposure-1-centre'
#: An option: the second view is the 80x60 of the frame around its most salient region
#: (spectral residual), within SALIENT_SHIFT of the centre, instead of the fixed centre.
#: Not the default: on 4 validation folds of the scene-version-2 pool (seeds 0 / 1) wrong
#: of 840 at the end of adaptation 36 / 49 against 46 / 50, after a full retrain 37 / 43
#: against 30 / 31 (dice 17 / 22 against 15 / 15); in the wrong images the fixed centre
#: held the object but for dice hidden behind their stand, and saliency is drawn to the
#: stand's edges. It costs 0.5-0.8 ms more per frame (thread CPU, load 2.9): over budget.
SALIENT_PREPROCESSING = 'exposure-1-salient'
#: Name of the current preprocessing (stored in every model file).
PREPROCESSING = CENTRE_PREPROCESSING
PREPROCESSINGS = (LEGACY_PREPROCESSING, EXPOSURE_PREPROCESSING, CENTRE_PREPROCESSING,
                  SALIENT_PREPROCESSING)
#: Largest shift (x, y) of the salient view from the centre, in pixels of the 160x120 frame.
SALIENT_SHIFT = (24, 18)
#: The frame size the centre view is cut from (any input is resized to it first).
FRAME_WIDTH = 2 * WIDTH
FRAME_HEIGHT = 2 * HEIGHT
#: Auto-exposure: target of the centre-weighted mean luminance (0..1) and gain limits.
EXPOSURE_TARGET = 0.45
EXPOSURE_GAIN = (0.5, 4.0)
#: Width of the centre weighting (a Gaussian), as a fraction of the image's width/height.
METERING_SIGMA = 0.25
#: Image sizes accepted from a camera (pixels).
MIN_SIDE = 8
MAX_SIDE = 8192

_CHANNELS = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1}
ENCODINGS = tuple(_CHANNELS)


def image_from_fields(encoding, height, width, step, data):
    """Return an HxWx3 uint8 RGB array from the fields of a sensor_msgs/Image.

    Raises ValueError with a one-line reason for unsupported encodings or sizes.
    """
    enc = str(encoding).lower()
    if enc not in _CHANNELS:
        raise ValueError(f'unsupported image encoding {encoding!r} '
                         f'(supported: {", ".join(ENCODINGS)})')
    height, width, step = int(height), int(width), int(step)
    if not (MIN_SIDE <= height <= MAX_SIDE and MIN_SIDE <= width <= MAX_SIDE):
        raise ValueError(f'unsupported image size {width}x{height} '
                         f'(each side {MIN_SIDE}..{MAX_SIDE} px)')
    channels = _CHANNELS[enc]
    if step < width * channels:
        raise ValueError(f'image step {step} too small for {width} px of {enc}')
    try:
        buf = np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        buf = np.asarray(data, dtype=np.uint8).ravel()
    if buf.size != step * height:
        raise ValueError(f'image data has {buf.size} bytes, expected {step * height} '
                         f'({height} rows of {step})')
    rows = buf.reshape(height, step)[:, :width * channels]
    pixels = rows.reshape(height, width, channels)
    return to_rgb(pixels, enc)


def to_rgb(pixels, encoding):
    """Convert an HxWxC uint8 array in `encoding` to a contiguous HxWx3 RGB array."""
    enc = str(encoding).lower()
    if enc == 'rgb8':
        return np.ascontiguousarray(pixels)
    if enc == 'bgr8':
        return np.ascontiguousarray(pixels[:, :, ::-1])
    if enc == 'rgba8':
        return np.ascontiguousarray(pixels[:, :, :3])
    if enc == 'bgra8':
        return np.ascontiguousarray(pixels[:, :, 2::-1])
    if enc == 'mono8':
        return np.ascontiguousarray(np.repeat(pixels.reshape(pixels.shape[0],
                                                             pixels.shape[1], 1), 3, axis=2))
    raise ValueError(f'unsupported image encoding {encoding!r}')


def check_rgb(image):
    """Validate an RGB image array (HxWx3 uint8); return it, or raise ValueError."""
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f'expected an HxWx3 RGB image, got shape {arr.shape}')
    if arr.dtype != np.uint8:
        raise ValueError(f'expected uint8 pixels, got {arr.dtype}')
    h, w = arr.shape[:2]
    if not (MIN_SIDE <= h <= MAX_SIDE and MIN_SIDE <= w <= MAX_SIDE):
        raise ValueError(f'unsupported image size {w}x{h}')
    return arr


def resize(image, width=WIDTH, height=HEIGHT):
    """Resize an RGB image to the network's 80x60 (area interpolation) or (width, height).

    To another size, an image smaller than the target is enlarged bilinearly (area would
    repeat pixels); to 80x60 it is always area interpolation, as before.
    """
    arr = check_rgb(image)
    if arr.shape[0] == height and arr.shape[1] == width:
        return arr
    grow = (width, height) != (WIDTH, HEIGHT) and (arr.shape[0] < height or arr.shape[1] < width)
    return cv2.resize(arr, (width, height),
                      interpolation=cv2.INTER_LINEAR if grow else cv2.INTER_AREA)


def centre_views(image):
    """Return (full, centre): the 80x60 view of the 160x120 frame and its centre 80x60."""
    frame = resize(image, FRAME_WIDTH, FRAME_HEIGHT)
    top, left = (FRAME_HEIGHT - HEIGHT) // 2, (FRAME_WIDTH - WIDTH) // 2
    centre = frame[top:top + HEIGHT, left:left + WIDTH]
    return resize(frame), centre


def spectral_saliency(frame):
    """Return the spectral-residual saliency (Hou & Zhang 2007) of a frame, 80x60 float32.

    The log amplitude spectrum of the 64x48 grey image less its local average (what is
    not expected of a natural image), back with the original phase: large where the frame
    has something unlike its surroundings (an object against flat walls).
    """
    grey = cv2.cvtColor(check_rgb(frame), cv2.COLOR_RGB2GRAY)
    small = cv2.resize(grey, (64, 48), interpolation=cv2.INTER_AREA).astype(np.float32)
    spec = np.fft.fft2(small)
    log_amp = np.log(np.abs(spec) + 1e-6).astype(np.float32)
    residual = log_amp - cv2.blur(log_amp, (3, 3))
    sal = np.abs(np.fft.ifft2(np.exp(residual) * np.exp(1j * np.angle(spec)))) ** 2
    sal = cv2.GaussianBlur(sal.astype(np.float32), (0, 0), 2.5)
    return cv2.resize(sal, (WIDTH, HEIGHT), interpolation=cv2.INTER_LINEAR)


def salient_origin(frame):
    """Return (top, left) in the 160x120 `frame` of the 80x60 window of most saliency.

    The window moves at most SALIENT_SHIFT from the centre, in steps of 2 pixels; ties
    keep the position nearest the centre's row-major order (the first found).
    """
    sal = spectral_saliency(frame)
    ii = cv2.integral(sal.astype(np.float64))  # (61, 81), at half the frame's resolution
    dx, dy = SALIENT_SHIFT[0] // 2, SALIENT_SHIFT[1] // 2
    t0, l0 = (HEIGHT - HEIGHT // 2) // 2, (WIDTH - WIDTH // 2) // 2
    tops = np.arange(t0 - dy, t0 + dy + 1)[:, None]
    lefts = np.arange(l0 - dx, l0 + dx + 1)[None, :]
    h, w = HEIGHT // 2, WIDTH // 2
    sums = (ii[tops + h, lefts + w] - ii[tops, lefts + w] - ii[tops + h, lefts]
            + ii[tops, lefts])
    r, c = np.unravel_index(int(np.argmax(sums)), sums.shape)
    return 2 * int(tops[r, 0]), 2 * int(lefts[0, c])


def salient_views(image):
    """Return (full, salient): the 80x60 view of the frame and its most salient 80x60."""
    frame = resize(image, FRAME_WIDTH, FRAME_HEIGHT)
    top, left = salient_origin(frame)
    return resize(frame), frame[top:top + HEIGHT, left:left + WIDTH]


def _metering_weights():
    yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    w = np.exp(-0.5 * (((xx - (WIDTH - 1) / 2) / (METERING_SIGMA * WIDTH)) ** 2
                       + ((yy - (HEIGHT - 1) / 2) / (METERING_SIGMA * HEIGHT)) ** 2))
    # Luminance (Rec. 601) weights folded in: one dot product meters an HxWx3 image.
    lum = np.array([0.299, 0.587, 0.114])
    return (w[:, :, None] * lum / w.sum()).astype(np.float32)


_METERING = _metering_weights()


def exposure_gain(small):
    """Return the auto-exposure gain of an 80x60 RGB image scaled to 0..1."""
    level = float(np.tensordot(small, _METERING, axes=3))
    lo, hi = EXPOSURE_GAIN
    return float(np.clip(EXPOSURE_TARGET / max(level, 1e-6), lo, hi))


def auto_exposure(small):
    """Return an 80x60 RGB image (0..1) exposed to EXPOSURE_TARGET (highlights saturate)."""
    return np.minimum(small * exposure_gain(small), 1.0, dtype=np.float32)


def channels_of(method):
    """Return the number of input channels a preprocessing gives (3 or 6)."""
    return 6 if check_preprocessing(method) in (CENTRE_PREPROCESSING,
                                                SALIENT_PREPROCESSING) else 3


def check_preprocessing(method):
    """Return `method` if it names a known preprocessing, else raise ValueError."""
    if method not in PREPROCESSINGS:
        raise ValueError(f'unknown preprocessing {method!r} (known: {", ".join(PREPROCESSINGS)})')
    return method


def preprocess(image, method=PREPROCESSING):
    """Return the network input of one RGB image: float32 array (C, 60, 80), normalised.

    `method` is the preprocessing a model was trained with (its file names it); C is
    `channels_of(method)`: 3, or 6 for the full view followed by the centre view.
    """
    check_preprocessing(method)
    scale = np.float32(1.0 / 255.0)
    if method in (CENTRE_PREPROCESSING, SALIENT_PREPROCESSING):
        views = centre_views if method == CENTRE_PREPROCESSING else salient_views
        full, centre = views(image)
        full = full.astype(np.float32) * scale
        gain = np.float32(exposure_gain(full))
        both = np.concatenate([full, centre.astype(np.float32) * scale], axis=2)
        small = np.minimum(both * gain, 1.0, dtype=np.float32)
    else:
        small = resize(image).astype(np.float32) * scale
        if method != LEGACY_PREPROCESSING:
            small = auto_exposure(small)
    return ((small - MEAN) / STD).transpose(2, 0, 1).copy()


def preprocess_batch(images, method=PREPROCESSING):
    """Return the stacked network inputs (N, C, 60, 80) of a sequence of RGB images."""
    if len(images) == 0:
        return np.zeros((0, channels_of(method), HEIGHT, WIDTH), np.float32)
    check_preprocessing(method)
    return np.stack([preprocess(img, method) for img in images])


def load_image(path):
    """Read an image file as RGB uint8; ValueError with a one-line reason when unreadable."""
    if not os.path.isfile(str(path)):
        raise ValueError(f'cannot read image {path}: no such file')
    data = np.fromfile(str(path), dtype=np.uint8)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if bgr is None:
        raise ValueError(f'cannot read image {path}: not a decodable image')
    return check_rgb(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def encode_png(image):
    """Return PNG bytes of an RGB image."""
    ok, buf = cv2.imencode('.png', cv2.cvtColor(check_rgb(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError('PNG encoding failed')
    return buf.tobytes()

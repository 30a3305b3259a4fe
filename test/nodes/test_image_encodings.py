"""
The image encodings ROS camera drivers publish, converted to the tracker's intensity image.

usb_cam and v4l2_camera publish rgb8/bgr8/mono8/yuv422 (UYVY) and yuv422_yuy2 (YUYV),
camera_aravis2 and spinnaker_camera_driver mono8/mono16, bayer_* and rgb8/bgr8.  Each
encoding's bytes are written here by hand from one colour scene (the layouts of
sensor_msgs/image_encodings.hpp), converted by `risley_ros.images.to_gray`, and compared with
the scene's luma (BT.601: 0.299 R + 0.587 G + 0.114 B) computed here; the marker the
tracker's detector finds in each must be where it is in the scene.  An encoding the tracker
does not know is refused with the reason.
"""

import math

import numpy as np
import pytest
from risley_core.imaging import MarkerDetector
from risley_ros.images import ENCODINGS, ImageError, to_gray
from sensor_msgs.msg import Image

H, W = 60, 80
CENTRE = (41.3, 27.6)  # (u, v) [px] of the marker
RADIUS = 6.0  # [px]
MARKER_RGB = (250.0, 200.0, 120.0)
BACKGROUND_RGB = (40.0, 25.0, 60.0)


def scene() -> np.ndarray:
    """Return the scene as (H, W, 3) RGB floats in [0, 255]: an anti-aliased disc."""
    v, u = np.mgrid[0:H, 0:W].astype(float)
    # coverage of each pixel by the disc, from 8 x 8 subsamples
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    cover = np.zeros((H, W))
    for dy in sub:
        for dx in sub:
            cover += np.hypot(u + dx - CENTRE[0], v + dy - CENTRE[1]) <= RADIUS
    cover /= 64
    fg, bg = np.array(MARKER_RGB), np.array(BACKGROUND_RGB)
    return bg + cover[..., None] * (fg - bg)


def luma(rgb: np.ndarray) -> np.ndarray:
    return 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]


def message(encoding: str, pixels: np.ndarray, bigendian: bool = False) -> Image:
    """Return an Image of `pixels` (H, W[, channels]), rows padded by 4 bytes as drivers may."""
    dtype = pixels.dtype.newbyteorder('>' if bigendian else '<')
    rows = pixels.astype(dtype).reshape(H, -1).view(np.uint8)
    padded = np.zeros((H, rows.shape[1] + 4), np.uint8)
    padded[:, :rows.shape[1]] = rows
    msg = Image(height=H, width=W, encoding=encoding, is_bigendian=bigendian,
                step=padded.shape[1])
    msg.data = padded.tobytes()
    return msg


def encoded(encoding: str, rgb: np.ndarray) -> tuple[Image, float]:
    """Return the scene in `encoding` and the full scale (255 or 65535) of its values."""
    sixteen = encoding.endswith('16') or encoding == '16UC1'
    scale = 257.0 if sixteen else 1.0
    dtype = np.uint16 if sixteen else np.uint8
    values = np.clip(np.rint(rgb * scale), 0, 255 * scale).astype(dtype)
    y = np.clip(np.rint(luma(rgb) * scale), 0, 255 * scale).astype(dtype)
    if encoding in ('mono8', '8UC1', 'mono16', '16UC1'):
        return message(encoding, y), 255 * scale
    if encoding in ('rgb8', 'rgb16'):
        return message(encoding, values), 255 * scale
    if encoding in ('bgr8', 'bgr16'):
        return message(encoding, values[..., ::-1]), 255 * scale
    if encoding in ('rgba8', 'bgra8'):
        order = values if encoding == 'rgba8' else values[..., ::-1]
        alpha = np.full((H, W, 1), 255, np.uint8)
        return message(encoding, np.concatenate([order, alpha], axis=2)), 255.0
    if encoding in ('uyvy', 'yuv422', 'yuyv', 'yuv422_yuy2'):
        chroma = np.full((H, W), 128, np.uint8)  # U on even pixels, V on odd: not luma
        pair = (chroma, y) if encoding in ('uyvy', 'yuv422') else (y, chroma)
        return message(encoding, np.stack(pair, axis=2)), 255.0
    if encoding.startswith('bayer_'):
        pattern = encoding[6:10]  # the colours of (0,0) (0,1) (1,0) (1,1)
        mosaic = np.zeros((H, W), dtype)
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            mosaic[dy::2, dx::2] = values[dy::2, dx::2, 'rgb'.index(pattern[k])]
        return message(encoding, mosaic), 255 * scale
    raise AssertionError(f'no writer for {encoding}')


@pytest.mark.parametrize('encoding', sorted(ENCODINGS))
def test_each_encoding_gives_the_scenes_luma_and_the_marker_where_it_is(encoding):
    rgb = scene()
    msg, full = encoded(encoding, rgb)
    gray = to_gray(msg)
    assert gray.shape == (H, W)
    assert gray.dtype == (np.uint16 if full > 255 else np.uint8)
    expected = luma(rgb) * full / 255.0
    error = np.abs(gray.astype(float) - expected) / full * 255.0  # in 8-bit levels
    if encoding.startswith('bayer_'):
        # demosaicing interpolates colours from neighbours: exact only where the scene is flat
        flat = np.hypot(*np.meshgrid(np.arange(W) - CENTRE[0], np.arange(H) - CENTRE[1]))
        flat = (np.abs(flat - RADIUS) > 3.0)
        flat[:2, :] = flat[-2:, :] = flat[:, :2] = flat[:, -2:] = False
        assert error[flat].max() <= 2.0, f'{encoding}: off by {error[flat].max():.1f} levels'
    else:
        assert error.max() <= 1.0, f'{encoding}: off by {error.max():.2f} levels'
    found = MarkerDetector().detect(gray)
    assert found is not None, encoding
    assert math.hypot(found.u - CENTRE[0], found.v - CENTRE[1]) < 0.1, (encoding, found)


def test_sixteen_bit_big_endian_is_read_as_it_is_sent():
    rgb = scene()
    y = np.rint(luma(rgb) * 257).astype(np.uint16)
    gray = to_gray(message('mono16', y, bigendian=True))
    assert np.array_equal(gray, y)


@pytest.mark.parametrize('encoding', ['32FC1', 'nv12', 'bayer_rggb32', 'jpeg', ''])
def test_an_unknown_encoding_is_refused_naming_it_and_the_known_ones(encoding):
    msg = Image(height=H, width=W, encoding=encoding, step=W, data=bytes(H * W * 4))
    with pytest.raises(ImageError, match=f"unsupported encoding '{encoding}'.*mono8.*bayer_rggb8"):
        to_gray(msg)


def test_a_bayer_image_smaller_than_its_pattern_is_refused():
    msg = Image(height=1, width=W, encoding='bayer_rggb8', step=W, data=bytes(W))
    with pytest.raises(ImageError, match='at least 2x2'):
        to_gray(msg)

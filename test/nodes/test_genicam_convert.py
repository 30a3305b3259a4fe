"""
The GenICam source's pixel conversions, on frames written by hand (no camera needed).

Mono10/12/14/16 in 16-bit containers to mono16 (shifted to fill 16 bits) and mono8 (the top 8
bits), Bayer mosaics demosaiced with GenICam's pattern names (BayerRG8: red at the top left),
RGB8 to BGR.  The fake camera offers Mono8, Mono16, RGB8 and the Bayer formats; these cover
the rest (test_camera_genicam.py streams the formats it has).
"""

import numpy as np
import pytest
from risley_camera_node.genicam import _convert, PIXEL_FORMATS


@pytest.mark.parametrize('name', ['Mono10', 'Mono12', 'Mono14', 'Mono16'])
def test_deep_mono_fills_16_bits_and_keeps_the_top_8(name):
    bits = PIXEL_FORMATS[name]
    full = (1 << bits) - 1
    raw = np.array([[0, 1, full // 2, full]], dtype=np.uint16)
    wide = _convert(raw, name, bits, 'mono16')
    assert wide.dtype == np.uint16
    assert list(wide[0]) == [v << (16 - bits) for v in raw[0]]
    assert wide[0, -1] >= 0xFFC0  # full scale is full scale whatever the depth
    gray = _convert(raw, name, bits, 'mono8')
    assert gray.dtype == np.uint8 and list(gray[0]) == [int(v) >> 8 for v in wide[0]]


def test_mono8_widened_to_mono16_and_to_bgr8():
    raw = np.array([[0, 128, 255]], dtype=np.uint8)
    assert list(_convert(raw, 'Mono8', 8, 'mono16')[0]) == [0, 128 << 8, 255 << 8]
    assert (_convert(raw, 'Mono8', 8, 'bgr8')[0] == raw[0][:, None]).all()


@pytest.mark.parametrize('name, red_at', [
    ('BayerRG8', (0, 0)), ('BayerGR8', (0, 1)), ('BayerGB8', (1, 0)), ('BayerBG8', (1, 1)),
])
def test_bayer_patterns_by_their_genicam_names(name, red_at):
    # A red scene: only the red sites of the 2 x 2 pattern are lit.
    mosaic = np.zeros((8, 8), np.uint8)
    mosaic[red_at[0]::2, red_at[1]::2] = 200
    bgr = _convert(mosaic, name, 8, 'bgr8')
    centre = bgr[2:6, 2:6].reshape(-1, 3).mean(axis=0)
    assert centre[2] > 150 and centre[0] < 20 and centre[1] < 20, centre  # red, not blue


def test_rgb8_becomes_bgr8_and_gray():
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[..., 0] = 255  # red
    bgr = _convert(rgb, 'RGB8', 8, 'bgr8')
    assert (bgr[..., 2] == 255).all() and (bgr[..., 0] == 0).all()
    gray = _convert(rgb, 'RGB8', 8, 'mono8')
    assert gray.shape == (2, 2) and (gray == 76).all()  # 0.299 x 255, as OpenCV weighs red

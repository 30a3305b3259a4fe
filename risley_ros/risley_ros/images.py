"""sensor_msgs/Image <-> numpy without cv_bridge (after cv_bridge's core.py logic)."""

from __future__ import annotations

import sys

import numpy as np
from sensor_msgs.msg import Image

# encoding -> (dtype, channels): the encodings of sensor_msgs/image_encodings that ROS camera
# drivers publish (usb_cam, v4l2_camera, camera_aravis2, spinnaker_camera_driver)
ENCODINGS = {
    'mono8': (np.uint8, 1),
    '8UC1': (np.uint8, 1),
    'mono16': (np.uint16, 1),
    '16UC1': (np.uint16, 1),
    'bgr8': (np.uint8, 3),
    'rgb8': (np.uint8, 3),
    'bgra8': (np.uint8, 4),
    'rgba8': (np.uint8, 4),
    'bgr16': (np.uint16, 3),
    'rgb16': (np.uint16, 3),
    # 4:2:2, two bytes a pixel: UYVY ('uyvy', and 'yuv422' as ROS names it) or YUYV
    'uyvy': (np.uint8, 2),
    'yuv422': (np.uint8, 2),
    'yuyv': (np.uint8, 2),
    'yuv422_yuy2': (np.uint8, 2),
    **{f'bayer_{p}{bits}': (np.uint8 if bits == 8 else np.uint16, 1)
       for p in ('rggb', 'bggr', 'gbrg', 'grbg') for bits in (8, 16)},
}
# The byte of a 4:2:2 pixel pair that is the pixel's luma: U Y V Y, or Y U Y V.
LUMA_CHANNEL = {'uyvy': 1, 'yuv422': 1, 'yuyv': 0, 'yuv422_yuy2': 0}


def _bayer_to_gray(pattern: str) -> int:
    """Return OpenCV's code for a ROS Bayer pattern (OpenCV names the second row's: cv_bridge)."""
    import cv2

    return {
        'rggb': cv2.COLOR_BayerBG2GRAY,
        'bggr': cv2.COLOR_BayerRG2GRAY,
        'gbrg': cv2.COLOR_BayerGR2GRAY,
        'grbg': cv2.COLOR_BayerGB2GRAY,
    }[pattern]


class ImageError(ValueError):
    """An Image message cannot be used; the message says why."""


def image_to_numpy(msg: Image) -> np.ndarray:
    """Return a view of the image as (height, width[, channels]), honouring step and endianness."""
    if msg.encoding not in ENCODINGS:
        raise ImageError(
            f"unsupported encoding '{msg.encoding}' (supported: {', '.join(ENCODINGS)})"
        )
    dtype, channels = ENCODINGS[msg.encoding]
    dt = np.dtype(dtype).newbyteorder('>' if msg.is_bigendian else '<')
    row = msg.width * channels * dt.itemsize
    if msg.height == 0 or msg.width == 0:
        raise ImageError('image has zero size')
    if msg.step < row or len(msg.data) < msg.step * msg.height:
        raise ImageError(
            f'image data too short: step {msg.step}, {len(msg.data)} bytes for '
            f'{msg.width}x{msg.height} {msg.encoding}'
        )
    buf = np.frombuffer(msg.data, dtype=np.uint8, count=msg.step * msg.height)
    rows = buf.reshape(msg.height, msg.step)[:, :row]
    arr = rows.view(dt).reshape(msg.height, msg.width, channels)
    if dt.byteorder not in ('=', '|') and (dt.byteorder == '>') != (sys.byteorder == 'big'):
        arr = arr.astype(dt.newbyteorder('='))
    return arr[:, :, 0] if channels == 1 else arr


def to_gray(msg: Image) -> np.ndarray:
    """
    Convert an Image message to a 2-D uint8 or uint16 intensity array (luma, BT.601 weights).

    Colour by OpenCV's conversion; 4:2:2 YUV by its Y bytes; a Bayer mosaic demosaiced to
    gray by OpenCV (bilinear); 16-bit colour and Bayer stay 16-bit.
    """
    arr = image_to_numpy(msg)
    encoding = msg.encoding
    if encoding in LUMA_CHANNEL:
        return np.ascontiguousarray(arr[:, :, LUMA_CHANNEL[encoding]])
    import cv2

    if encoding.startswith('bayer_'):
        if msg.width < 2 or msg.height < 2:
            raise ImageError(
                f'a {encoding} image must be at least 2x2, not {msg.width}x{msg.height}'
            )
        return cv2.cvtColor(np.ascontiguousarray(arr), _bayer_to_gray(encoding[6:10]))
    if arr.ndim == 2:
        return arr
    code = {
        'bgr8': cv2.COLOR_BGR2GRAY,
        'rgb8': cv2.COLOR_RGB2GRAY,
        'bgra8': cv2.COLOR_BGRA2GRAY,
        'rgba8': cv2.COLOR_RGBA2GRAY,
        'bgr16': cv2.COLOR_BGR2GRAY,
        'rgb16': cv2.COLOR_RGB2GRAY,
    }[encoding]
    return cv2.cvtColor(np.ascontiguousarray(arr), code)


def numpy_to_image(array: np.ndarray, encoding: str, stamp=None, frame_id: str = '') -> Image:
    """Build an Image with one copy of the pixel data into `data`."""
    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported encoding '{encoding}'")
    array = np.ascontiguousarray(array)
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = sys.byteorder == 'big'
    msg.step = int(array.strides[0])
    msg.data = array.tobytes()
    return msg

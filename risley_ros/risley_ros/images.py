"""sensor_msgs/Image <-> numpy without cv_bridge (after cv_bridge's core.py logic)."""

from __future__ import annotations

import sys

import numpy as np
from sensor_msgs.msg import Image

# encoding -> (dtype, channels)
ENCODINGS = {
    'mono8': (np.uint8, 1),
    '8UC1': (np.uint8, 1),
    'mono16': (np.uint16, 1),
    '16UC1': (np.uint16, 1),
    'bgr8': (np.uint8, 3),
    'rgb8': (np.uint8, 3),
    'bgra8': (np.uint8, 4),
    'rgba8': (np.uint8, 4),
}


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
    """Convert an Image message to a 2-D uint8 or uint16 intensity array."""
    arr = image_to_numpy(msg)
    if arr.ndim == 2:
        return arr
    import cv2

    code = {
        'bgr8': cv2.COLOR_BGR2GRAY,
        'rgb8': cv2.COLOR_RGB2GRAY,
        'bgra8': cv2.COLOR_BGRA2GRAY,
        'rgba8': cv2.COLOR_RGBA2GRAY,
    }[msg.encoding]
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

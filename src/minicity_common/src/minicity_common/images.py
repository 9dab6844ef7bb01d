"""sensor_msgs/Image <-> OpenCV arrays for every node that crosses images (the cv_bridge API, numpy 2).

The two calls keep cv_bridge's names and semantics (``imgmsg_to_cv2(msg, desired_encoding)``,
``cv2_to_imgmsg(image, encoding, header)``, encodings of sensor_msgs/image_encodings.h, bayer and
UYVY/YUYV conversions as cv_bridge maps them to OpenCV). Debian's ``python3-cv-bridge`` cannot serve
the stack: its native helper is compiled against numpy 1.x and its Python part uses numpy calls that
numpy 2 removed (``tostring``, ``newbyteorder``), while the project venv pins numpy 2. This module is
that conversion written once, honouring the row ``step`` (padded rows) and ``is_bigendian``; an
encoding it cannot turn into the requested one is refused with an error naming both.
"""
from __future__ import annotations

import sys

import cv2
import numpy as np
from sensor_msgs.msg import Image

# encoding -> (numpy dtype, channels, colour layout used for conversions)
ENCODINGS = {
    "bgr8": (np.uint8, 3, "bgr"), "rgb8": (np.uint8, 3, "rgb"),
    "bgra8": (np.uint8, 4, "bgra"), "rgba8": (np.uint8, 4, "rgba"),
    "mono8": (np.uint8, 1, "mono"), "8UC1": (np.uint8, 1, "mono"),
    "bgr16": (np.uint16, 3, "bgr"), "rgb16": (np.uint16, 3, "rgb"),
    "bgra16": (np.uint16, 4, "bgra"), "rgba16": (np.uint16, 4, "rgba"),
    "mono16": (np.uint16, 1, "mono"), "16UC1": (np.uint16, 1, "mono"),
    "yuv422": (np.uint8, 2, "uyvy"), "uyvy": (np.uint8, 2, "uyvy"),
    "yuv422_yuy2": (np.uint8, 2, "yuyv"), "yuyv": (np.uint8, 2, "yuyv"),
    "bayer_rggb8": (np.uint8, 1, "bayer_rggb"), "bayer_bggr8": (np.uint8, 1, "bayer_bggr"),
    "bayer_gbrg8": (np.uint8, 1, "bayer_gbrg"), "bayer_grbg8": (np.uint8, 1, "bayer_grbg"),
    "bayer_rggb16": (np.uint16, 1, "bayer_rggb"), "bayer_bggr16": (np.uint16, 1, "bayer_bggr"),
    "bayer_gbrg16": (np.uint16, 1, "bayer_gbrg"), "bayer_grbg16": (np.uint16, 1, "bayer_grbg"),
    "32FC1": (np.float32, 1, None), "64FC1": (np.float64, 1, None),   # depth/data images: passthrough only
}
_TO_BGR = {
    "rgb": cv2.COLOR_RGB2BGR, "bgra": cv2.COLOR_BGRA2BGR, "rgba": cv2.COLOR_RGBA2BGR, "mono": cv2.COLOR_GRAY2BGR,
    "uyvy": cv2.COLOR_YUV2BGR_UYVY, "yuyv": cv2.COLOR_YUV2BGR_YUY2,
    # OpenCV names a Bayer pattern by its second row's first two pixels (as cv_bridge maps them)
    "bayer_rggb": cv2.COLOR_BayerBG2BGR, "bayer_bggr": cv2.COLOR_BayerRG2BGR,
    "bayer_gbrg": cv2.COLOR_BayerGR2BGR, "bayer_grbg": cv2.COLOR_BayerGB2BGR,
}
_FROM_BGR = {"bgr": None, "rgb": cv2.COLOR_BGR2RGB, "bgra": cv2.COLOR_BGR2BGRA, "rgba": cv2.COLOR_BGR2RGBA,
             "mono": cv2.COLOR_BGR2GRAY}
_OUTPUTS = ("bgr8", "rgb8", "bgra8", "rgba8", "mono8")


class ImageEncodingError(ValueError):
    """An image message whose encoding or buffer cannot become the requested array."""


def _array(msg: Image) -> np.ndarray:
    """The message's pixels as an HxW[xC] array of its own encoding (padded rows dropped)."""
    if msg.encoding not in ENCODINGS:
        raise ImageEncodingError(f"unsupported image encoding {msg.encoding!r}; supported: {sorted(ENCODINGS)}")
    dtype, channels, _ = ENCODINGS[msg.encoding]
    dtype = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = msg.width * channels * dtype.itemsize
    if msg.width <= 0 or msg.height <= 0 or msg.step < row_bytes or len(msg.data) < msg.step * msg.height:
        raise ImageEncodingError(f"inconsistent {msg.encoding} image buffer: {msg.width}x{msg.height}, step "
                                 f"{msg.step} (needs >= {row_bytes}), {len(msg.data)} bytes")
    rows = np.frombuffer(msg.data, np.uint8, count=msg.step * msg.height).reshape(msg.height, msg.step)
    pixels = np.ascontiguousarray(rows[:, :row_bytes]).view(dtype)
    if dtype.itemsize > 1:
        pixels = pixels.astype(dtype.newbyteorder("="))   # native byte order for OpenCV
    shape = (msg.height, msg.width) if channels == 1 else (msg.height, msg.width, channels)
    return pixels.reshape(shape)


def imgmsg_to_cv2(msg: Image, desired_encoding: str = "bgr8") -> np.ndarray:
    """The image as an OpenCV array of ``desired_encoding`` (bgr8, rgb8, bgra8, rgba8, mono8 or passthrough).

    16-bit images are scaled to 8 bits (value / 256) as cv_bridge does for an 8-bit target.
    """
    pixels = _array(msg)
    if desired_encoding == "passthrough" or desired_encoding == msg.encoding:
        return pixels
    if desired_encoding not in _OUTPUTS:
        raise ImageEncodingError(f"cannot convert to {desired_encoding!r}; targets: {list(_OUTPUTS)} or passthrough")
    _, _, layout = ENCODINGS[msg.encoding]
    if layout is None:
        raise ImageEncodingError(f"{msg.encoding} is a data image (not colour): only passthrough, not "
                                 f"{desired_encoding}")
    if pixels.dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)
    bgr = pixels if layout == "bgr" else cv2.cvtColor(pixels, _TO_BGR[layout])
    code = _FROM_BGR[ENCODINGS[desired_encoding][2]]
    return np.ascontiguousarray(bgr if code is None else cv2.cvtColor(bgr, code))


def cv2_to_imgmsg(image: np.ndarray, encoding: str = "bgr8", header=None) -> Image:
    """A sensor_msgs/Image of ``image`` labelled ``encoding`` (its dtype and channels must fit it)."""
    if not isinstance(image, np.ndarray):
        raise ImageEncodingError(f"expected a numpy image, got {type(image).__name__}")
    if encoding not in ENCODINGS:
        raise ImageEncodingError(f"unsupported image encoding {encoding!r}; supported: {sorted(ENCODINGS)}")
    dtype, channels, _ = ENCODINGS[encoding]
    have = 1 if image.ndim == 2 else image.shape[2] if image.ndim == 3 else None
    if image.dtype != dtype or have != channels:
        raise ImageEncodingError(f"encoding {encoding} needs {channels} channel(s) of {np.dtype(dtype).name}, "
                                 f"got shape {image.shape} of {image.dtype}")
    image = np.ascontiguousarray(image)
    msg = Image(height=image.shape[0], width=image.shape[1], encoding=encoding,
                is_bigendian=int(sys.byteorder == "big"), step=image.shape[1] * channels * image.itemsize,
                data=image.tobytes())
    if header is not None:
        msg.header = header
    return msg

"""minicity_common.images: the encodings real cameras publish become bgr8, or get a clear refusal."""
import cv2
import numpy as np
import pytest
from sensor_msgs.msg import Image

from minicity_common.images import ImageEncodingError, cv2_to_imgmsg, imgmsg_to_cv2

RNG = np.random.default_rng(4)
BGR = RNG.integers(0, 256, (6, 8, 3), dtype=np.uint8)


def msg_of(array, encoding, pad=0, bigendian=False):
    arr = np.ascontiguousarray(array.astype(array.dtype.newbyteorder(">" if bigendian else "<")))
    rows = arr.reshape(arr.shape[0], -1).view(np.uint8)
    step = rows.shape[1] + pad
    data = np.zeros((arr.shape[0], step), np.uint8)
    data[:, :rows.shape[1]] = rows
    return Image(height=arr.shape[0], width=arr.shape[1], encoding=encoding, step=step,
                 is_bigendian=int(bigendian), data=data.tobytes())


@pytest.mark.parametrize("encoding, array", [
    ("bgr8", BGR), ("rgb8", BGR[:, :, ::-1]),
    ("bgra8", cv2.cvtColor(BGR, cv2.COLOR_BGR2BGRA)), ("rgba8", cv2.cvtColor(BGR, cv2.COLOR_BGR2RGBA)),
    ("bgr16", BGR.astype(np.uint16) * 256 + 17), ("rgb16", BGR[:, :, ::-1].astype(np.uint16) * 256 + 200),
])
def test_colour_encodings_round_to_the_same_bgr8(encoding, array):
    out = imgmsg_to_cv2(msg_of(array, encoding), "bgr8")
    assert out.dtype == np.uint8 and out.shape == BGR.shape
    np.testing.assert_array_equal(out, BGR)


def test_padded_rows_and_big_endian_16_bit():
    np.testing.assert_array_equal(imgmsg_to_cv2(msg_of(BGR, "bgr8", pad=13), "bgr8"), BGR)
    mono16 = RNG.integers(0, 65536, (5, 7), dtype=np.uint16)
    for enc in ("mono16", "16UC1"):
        out = imgmsg_to_cv2(msg_of(mono16, enc, pad=2, bigendian=True), "mono8")
        np.testing.assert_array_equal(out, (mono16 >> 8).astype(np.uint8))
        np.testing.assert_array_equal(imgmsg_to_cv2(msg_of(mono16, enc, bigendian=True), "passthrough"), mono16)


def test_mono8_becomes_grey_bgr8():
    grey = RNG.integers(0, 256, (6, 8), dtype=np.uint8)
    out = imgmsg_to_cv2(msg_of(grey, "mono8"), "bgr8")
    assert out.shape == (6, 8, 3)
    for c in range(3):
        np.testing.assert_array_equal(out[:, :, c], grey)


def test_yuv422_uyvy_and_yuyv_decode_like_opencv():
    # a flat colour encoded by hand as UYVY (U Y0 V Y1): a real camera's bytes, not OpenCV's round trip
    y, u, v = 120, 90, 200
    uyvy = np.tile(np.array([u, y, v, y], np.uint8), (4, 4)).reshape(4, 8, 2)
    yuyv = np.tile(np.array([y, u, y, v], np.uint8), (4, 4)).reshape(4, 8, 2)
    a = imgmsg_to_cv2(msg_of(uyvy, "yuv422"), "bgr8")
    b = imgmsg_to_cv2(msg_of(yuyv, "yuv422_yuy2"), "bgr8")
    np.testing.assert_array_equal(a, b)
    # BT.601: V above 128 makes it red-ish, U below 128 makes it less blue
    bb, gg, rr = (int(c) for c in a[0, 0])
    assert rr > gg and rr > bb and a.shape == (4, 8, 3)
    assert np.all(a == a[0, 0])


def test_bayer_rggb_of_a_red_scene_is_red():
    mosaic = np.zeros((8, 8), np.uint8)
    mosaic[0::2, 0::2] = 250                      # R sites of an RGGB pattern
    out = imgmsg_to_cv2(msg_of(mosaic, "bayer_rggb8"), "bgr8")
    centre = out[2:6, 2:6].reshape(-1, 3).mean(axis=0)
    assert centre[2] > 200 and centre[0] < 30 and centre[1] < 30


@pytest.mark.parametrize("msg, words", [
    (Image(height=2, width=2, encoding="jpeg", step=4, data=bytes(8)), ["jpeg", "supported"]),
    (Image(height=2, width=2, encoding="32FC1", step=8, data=bytes(16)), ["32FC1", "passthrough"]),
    (Image(height=4, width=4, encoding="bgr8", step=12, data=bytes(20)), ["inconsistent", "step 12"]),
])
def test_unusable_images_are_refused_by_name(msg, words):
    with pytest.raises(ImageEncodingError) as err:
        imgmsg_to_cv2(msg, "bgr8")
    for word in words:
        assert word in str(err.value)


def test_cv2_to_imgmsg_round_trip_and_type_check():
    msg = cv2_to_imgmsg(BGR, "bgr8")
    assert (msg.width, msg.height, msg.step, msg.encoding) == (8, 6, 24, "bgr8")
    np.testing.assert_array_equal(imgmsg_to_cv2(msg, "rgb8"), BGR[:, :, ::-1])
    with pytest.raises(ImageEncodingError, match="mono8 needs 1 channel"):
        cv2_to_imgmsg(BGR, "mono8")

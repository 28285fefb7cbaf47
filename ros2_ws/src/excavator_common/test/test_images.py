"""Compressed images as image_transport's compressed plugin writes them (images.py)."""
from excavator_common import images
import numpy as np
import pytest


def picture():
    rng = np.random.default_rng(3)
    img = np.zeros((48, 64, 3), np.uint8)
    img[10:30, 5:40] = (200, 30, 10)          # a red block: rgb order must survive
    img += rng.integers(0, 20, img.shape, dtype=np.uint8)
    return img


def test_png_is_lossless_and_keeps_rgb_order():
    img = picture()
    fmt, data = images.encode(img, 'png')
    assert fmt == 'rgb8; png compressed bgr8'
    back, why = images.decode(fmt, data)
    assert why == 'ok'
    assert np.array_equal(back, img)


def test_jpeg_is_close_and_smaller():
    img = picture()
    fmt, data = images.encode(img, 'jpeg', jpeg_quality=90)
    back, why = images.decode(fmt, data)
    assert why == 'ok' and back.shape == img.shape
    assert np.abs(back.astype(int) - img.astype(int)).mean() < 6.0
    assert back[20, 20, 0] > 150 and back[20, 20, 2] < 60   # still red, not blue
    assert len(data) < img.nbytes


def test_bad_input_says_what_is_wrong():
    assert 'not supported' in images.decode('rgb8; tiff compressed bgr8', b'xx')[1]
    assert 'without data' in images.decode('png', b'')[1]
    assert 'could not be decoded' in images.decode('png', b'\x89PNG garbage')[1]
    with pytest.raises(ValueError, match='not one of'):
        images.encode(picture(), 'webp')

"""Compressed images (sensor_msgs/CompressedImage) as image_transport's `compressed` plugin
writes them, without rclpy: the topic is the raw one plus '/compressed', and `format` reads
'<raw encoding>; <png|jpeg> compressed <bgr8|mono8>' (what Foxglove, RViz and
compressed_image_transport decode).

PNG is lossless: a decoded image has the raw image's pixels, so perception gives the same
results from it (the default). JPEG is several times smaller and lossy: fine for a person
watching, not for stereo matching. OpenCV (already a dependency, for SGBM) does the coding.
"""
from typing import Optional, Tuple

import numpy as np

FORMATS = ('png', 'jpeg')


def encode(rgb: np.ndarray, fmt: str = 'png', jpeg_quality: int = 90,
           png_level: int = 1) -> Tuple[str, bytes]:
    """(format, data) of an rgb8 (H, W, 3) image; png_level 0-9, jpeg_quality 1-100."""
    import cv2
    if fmt not in FORMATS:
        raise ValueError(f'compressed format {fmt!r} is not one of {", ".join(FORMATS)}')
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    if fmt == 'png':
        ok, buf = cv2.imencode('.png', bgr, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    else:
        ok, buf = cv2.imencode('.jpg', bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:
        raise ValueError(f'OpenCV could not encode a {rgb.shape} image as {fmt}')
    return f'rgb8; {fmt} compressed bgr8', buf.tobytes()


def decode(fmt: str, data) -> Tuple[Optional[np.ndarray], str]:
    """(rgb uint8 (H, W, 3), 'ok') of a CompressedImage's format and data, or None and why."""
    import cv2
    kind = fmt.split(';')[-1].strip().split(' ')[0].lower() if fmt else ''
    if kind not in ('png', 'jpeg', 'jpg'):
        return None, (f'compressed format {fmt!r} is not supported (png or jpeg, as '
                      "image_transport's compressed plugin writes)")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if buf.size == 0:
        return None, 'compressed image without data'
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        return None, f'{kind} data of {buf.size} B could not be decoded (truncated or corrupt?)'
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = img[:, :, :3]
    if img.dtype != np.uint8:
        return None, f'decoded {kind} has {img.dtype} pixels; 8-bit images only'
    return np.ascontiguousarray(img[:, :, ::-1]), 'ok'

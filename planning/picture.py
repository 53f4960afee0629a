"""Raster picture -> grey image -> binary foreground mask.

Only PNG and JPEG are accepted. Their headers are read first (PNG IHDR, JPEG SOFn) so that a
picture over the pixel budget is rejected before anything is decoded: decoding a picture that
claims 100,000 x 100,000 pixels would allocate tens of gigabytes.
"""

from __future__ import annotations

import logging
import os
import struct
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import Field

from planning.errors import (
    EmptyPictureError,
    InvalidOptionsError,
    PictureTooLargeError,
    UnreadablePictureError,
)
from planning.options_model import SettingsModel

log = logging.getLogger(__name__)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8"
# SOF0..SOF15 carry the frame size; C4 (DHT), C8 (JPG extension) and CC (DAC) share the range.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers without a length field: TEM, RST0..RST7, SOI.
_JPEG_STANDALONE = frozenset({0x01, *range(0xD0, 0xD8), 0xD8})


def _png_size(data: bytes) -> tuple[int, int]:
    """(width, height) in px from the IHDR chunk that must follow the PNG signature."""
    if len(data) < 24 or data[12:16] != b"IHDR":
        raise UnreadablePictureError("truncated or corrupt PNG: no IHDR header after the signature")
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) in px from the first SOFn segment of a JPEG stream."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            raise UnreadablePictureError(f"corrupt JPEG: expected a marker at byte {i}")
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in _JPEG_STANDALONE:
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in _JPEG_SOF:
            if i + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return width, height
        if marker == 0xDA or length < 2:  # scan data before any frame header, or bad length
            break
        i += 2 + length
    raise UnreadablePictureError("truncated or corrupt JPEG: no frame header (SOF) found")


def picture_size(data: bytes) -> tuple[int, int]:
    """(width, height) in px of PNG or JPEG bytes, from the header only (nothing is decoded).

    Raises:
        UnreadablePictureError: not a PNG/JPEG, or the header is truncated or corrupt.
    """
    if data.startswith(PNG_SIGNATURE):
        width, height = _png_size(data)
    elif data.startswith(JPEG_SOI):
        width, height = _jpeg_size(data)
    else:
        raise UnreadablePictureError(
            f"not a PNG or JPEG picture (starts with {data[:8].hex(' ')}); "
            "convert it to PNG or JPEG"
        )
    if width == 0 or height == 0:
        raise UnreadablePictureError(f"the picture header gives a size of {width} x {height} px")
    return width, height


def read_source(source: bytes | bytearray | memoryview | str | os.PathLike[str]) -> bytes:
    """The bytes of a picture given as bytes or a file path (UnreadablePictureError if unreadable)."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return bytes(source)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            return path.read_bytes()
        except FileNotFoundError:
            raise UnreadablePictureError(f"picture file not found: {path}") from None
        except OSError as exc:
            raise UnreadablePictureError(f"cannot read picture file {path}: {exc}") from None
    raise TypeError(f"picture source must be bytes or a path, got {type(source).__name__}")


def _to_grey_uint8(image: np.ndarray) -> np.ndarray:
    """Decoded image (grey, BGR or BGRA; 8 or 16 bit) -> uint8 grey, alpha composited on white."""
    if image.dtype == np.uint16:
        image = (image.astype(np.float64) / 257.0).round().astype(np.uint8)
    elif image.dtype != np.uint8:
        raise UnreadablePictureError(f"unsupported pixel type {image.dtype}")
    if image.ndim == 2:
        return image
    channels = image.shape[2]
    if channels == 1:
        return image[:, :, 0]
    grey = cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
    if channels == 3:
        return grey
    alpha = image[:, :, 3].astype(np.float64) / 255.0
    return (grey * alpha + 255.0 * (1.0 - alpha)).round().astype(np.uint8)


def load_grey(
    source: bytes | bytearray | memoryview | str | os.PathLike[str],
    max_pixels: int = 40_000_000,
) -> np.ndarray:
    """Decode a PNG/JPEG picture to an 8-bit grey image.

    Args:
        source: the encoded picture bytes, or the path of a PNG/JPEG file.
        max_pixels: largest accepted width x height, px; checked on the header before decoding.

    Returns:
        (rows, cols) uint8 grey image; transparent pixels are composited on white.

    Raises:
        EmptyPictureError: zero bytes.
        UnreadablePictureError: missing file, not a PNG/JPEG, truncated or corrupt data.
        PictureTooLargeError: width x height over ``max_pixels``.
    """
    if isinstance(max_pixels, bool) or not isinstance(max_pixels, int) or max_pixels <= 0:
        raise InvalidOptionsError(f"max_pixels must be a positive integer, got {max_pixels!r}")
    data = read_source(source)
    if not data:
        where = f" ({source})" if isinstance(source, (str, os.PathLike)) else ""
        raise EmptyPictureError(f"the picture is empty (0 bytes){where}")
    width, height = picture_size(data)
    if width * height > max_pixels:
        raise PictureTooLargeError(
            f"the picture is {width} x {height} px = {width * height:,} px, over the budget of "
            f"{max_pixels:,} px; scale it down or raise max_pixels"
        )
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise UnreadablePictureError(
            f"the {width} x {height} px picture could not be decoded (truncated or corrupt data)"
        )
    if image.shape[0] != height or image.shape[1] != width:
        raise UnreadablePictureError(
            f"decoded size {image.shape[1]} x {image.shape[0]} px differs from the header's "
            f"{width} x {height} px"
        )
    grey = _to_grey_uint8(image)
    log.debug("decoded picture %d x %d px (%s)", width, height, image.dtype)
    return grey


class ThresholdOptions(SettingsModel):
    """How a grey picture becomes foreground (to trace) and background.

    Attributes:
        method: "otsu" picks the level from the histogram; "fixed" uses ``level``.
        level: grey level 0-255 for "fixed": pixels above it are light, the rest dark.
        invert: None = auto: the background is the class that covers most of the picture's
            one-pixel border (if the border is split evenly, the class covering most of the
            picture), so dark ink on a light page and light ink on a dark page both come out as
            foreground. False = dark pixels are the foreground; True = light pixels are.
        min_contrast: "otsu" only: when the mean grey levels of the two classes differ by less
            than this (a blank page with sensor or JPEG noise), nothing is foreground.
    """

    method: Literal["otsu", "fixed"] = "otsu"
    level: int = Field(default=128, ge=0, le=255)
    invert: bool | None = None
    min_contrast: int = Field(default=32, ge=0, le=255)


def _light_is_foreground(light: np.ndarray) -> bool:
    """Auto polarity: the background dominates the border (then the whole picture)."""
    border = np.concatenate([light[0, :], light[-1, :], light[1:-1, 0], light[1:-1, -1]])
    light_border = 2 * int(np.count_nonzero(border)) - border.size
    if light_border != 0:
        return light_border < 0
    return 2 * int(np.count_nonzero(light)) < light.size


def binarise(grey: np.ndarray, options: ThresholdOptions = ThresholdOptions()) -> np.ndarray:
    """Threshold a grey picture into a foreground mask.

    Args:
        grey: (rows, cols) uint8 grey image.
        options: threshold method, level and polarity.

    Returns:
        (rows, cols) uint8 array: 255 where the picture has foreground (ink), 0 elsewhere.
    """
    if grey.ndim != 2 or grey.dtype != np.uint8 or grey.size == 0:
        raise InvalidOptionsError(
            f"binarise needs a non-empty 2-D uint8 grey image, got {grey.dtype} {grey.shape}"
        )
    if options.method == "otsu":
        level, _ = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    else:
        level = options.level
    light = grey > level
    if options.method == "otsu":
        n_light = int(np.count_nonzero(light))
        if n_light in (0, light.size) or (
            float(grey[light].mean()) - float(grey[~light].mean()) < options.min_contrast
        ):
            log.debug("otsu level %s: contrast < %d, no foreground", level, options.min_contrast)
            return np.zeros_like(grey)
    foreground_light = options.invert if options.invert is not None else _light_is_foreground(light)
    mask = light if foreground_light else ~light
    log.debug("threshold %s level %s, foreground %s", options.method, level,
              "light" if foreground_light else "dark")
    return mask.astype(np.uint8) * 255

"""The largest image srvo accepts, checked before any buffer is made.

The same numbers live in Rust (``crates/vo-core/src/limits.rs``), so a size that passes here
also passes there, and a size that would not fit in memory is an error instead of an abort.
A 16384-pixel side covers every camera in use (8K video is 7680×4320); 2²⁶ pixels in all is
64 Mpx, 256 MiB per float32 plane.
"""

from __future__ import annotations

__all__ = ["MAX_IMAGE_PIXELS", "MAX_IMAGE_SIDE", "check_image_size"]

MAX_IMAGE_SIDE = 16384
"""Largest width or height, pixels."""
MAX_IMAGE_PIXELS = 1 << 26
"""Largest ``width × height``."""


def check_image_size(width: int, height: int, what: str = "image") -> None:
    """Raises ``ValueError`` naming ``what`` unless ``1 ≤ width, height ≤ MAX_IMAGE_SIDE`` and
    ``width·height ≤ MAX_IMAGE_PIXELS``.

    Examples:
        >>> check_image_size(640, 480)
        >>> check_image_size(100000, 100000, "camera")
        Traceback (most recent call last):
        ...
        ValueError: camera: 100000x100000 is over the limit (16384 a side, 67108864 pixels)
    """
    if width < 1 or height < 1:
        raise ValueError(f"{what}: size must be positive, got {width}x{height}")
    if max(width, height) > MAX_IMAGE_SIDE or width * height > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"{what}: {width}x{height} is over the limit "
            f"({MAX_IMAGE_SIDE} a side, {MAX_IMAGE_PIXELS} pixels)"
        )

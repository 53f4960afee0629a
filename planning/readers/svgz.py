"""Compressed SVG (``.svgz``): gzip data inflated under a size budget before it is sniffed again.

A gzip bomb (a few kB that inflate to gigabytes) is stopped while inflating: at most
``MAX_SVGZ_BYTES`` are ever produced, and more than that is refused with
:class:`planning.errors.DecompressedTooLargeError`. Only an SVG may be compressed; concatenated
gzip members (which ``gzip`` itself accepts) are inflated one after another within the same budget.
"""

from __future__ import annotations

import zlib

from planning.errors import DecompressedTooLargeError, UnreadablePictureError

GZIP_MAGIC = b"\x1f\x8b"
MAX_SVGZ_BYTES = 64_000_000
"""Largest inflated SVG accepted, bytes (the SVG reader's own element and point budgets still apply)."""


def inflate_svgz(data: bytes, max_bytes: int = MAX_SVGZ_BYTES) -> bytes:
    """The inflated bytes of gzip ``data``, at most ``max_bytes`` of them.

    Raises:
        DecompressedTooLargeError: the data inflates to more than ``max_bytes``.
        UnreadablePictureError: the data is not valid gzip (truncated, bad checksum, garbage).
    """
    out = bytearray()
    rest = bytes(data)
    while rest:
        inflater = zlib.decompressobj(16 + zlib.MAX_WBITS)  # gzip header and trailer
        try:
            chunk = inflater.decompress(rest, max_bytes - len(out) + 1)
        except zlib.error as exc:
            raise UnreadablePictureError(f"compressed data (gzip) is corrupt: {exc}") from None
        out += chunk
        if len(out) > max_bytes:
            raise DecompressedTooLargeError(
                f"the compressed drawing inflates to more than {max_bytes:,} bytes; "
                "simplify it or send a plain SVG within the job's payload limit"
            )
        if not inflater.eof:
            raise UnreadablePictureError("compressed data (gzip) is truncated")
        rest = inflater.unused_data
        if rest and not rest.startswith(GZIP_MAGIC):
            if rest.strip(b"\x00"):  # gzip tolerates zero padding after the last member, nothing else
                raise UnreadablePictureError("compressed data (gzip) has trailing garbage")
            rest = b""
    return bytes(out)

"""Uploads made distinct for the benchmarks that drive ``seg2reg serve``.

The service answers an upload it has seen from its result cache (``service/rest/result_cache.py``,
keyed by the bytes' SHA-256), so a benchmark that sends one file many times measures cache hits,
not inferences. ``distinct_copy`` changes the bytes and not the pixels a decoder reads.
"""

from __future__ import annotations

import zlib


def distinct_copy(data: bytes, number: int) -> bytes:
    """``data`` made distinct by ``number`` without changing what a decoder reads: a JPEG comment
    segment after the start marker, a PNG ``tEXt`` chunk after ``IHDR``, else bytes appended."""
    text = f"seg2reg bench upload {number}".encode()
    if data[:2] == b"\xff\xd8":
        return data[:2] + b"\xff\xfe" + (len(text) + 2).to_bytes(2, "big") + text + data[2:]
    if data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR":
        chunk = b"tEXt" + b"Comment\x00" + text
        encoded = (len(chunk) - 4).to_bytes(4, "big") + chunk + zlib.crc32(chunk).to_bytes(4, "big")
        return data[:33] + encoded + data[33:]
    return data + b"\x00" + text

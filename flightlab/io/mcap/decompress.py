"""Bounded chunk decompression: never more output than the chunk declares.

A chunk declares its uncompressed size; a size larger than its compressed bytes could hold
(:func:`most_output`) is refused before anything is inflated, and the data is
stream-decompressed with the declared size as the limit (plus one byte, to notice data that
expands further), so corrupt or hostile data costs at most the declared size in memory, and
the caller bounds the declared size first.
"""
from __future__ import annotations

ZSTD_RATIO = 32768
"""zstd's largest expansion: a block of at most 128 KiB costs at least 4 bytes (an RLE block
of zeros compresses 32700:1) ..."""
LZ4_RATIO = 256
"""... and LZ4's: a match's length grows by 255 bytes a byte (zeros compress 255:1) ..."""
SLACK_BYTES = 1 << 17
"""... plus one block [bytes]."""


def most_output(compression: str, stored: int) -> int:
    """The largest output [bytes] ``stored`` bytes of ``compression`` data can decompress to
    (``stored`` itself without compression); -1 for an unknown compression."""
    ratio = {"": 1, "zstd": ZSTD_RATIO, "lz4": LZ4_RATIO}.get(compression)
    if ratio is None:
        return -1
    return stored if ratio == 1 else ratio * stored + SLACK_BYTES


class ChunkDataError(ValueError):
    """Chunk data that does not decompress to the declared size."""


def decompress(compression: str, data: bytes, size: int) -> bytes:
    """The uncompressed bytes of a chunk.

    Parameters
    ----------
    compression : str
        ``"zstd"``, ``"lz4"`` or ``""`` (none).
    data : bytes
        The chunk's compressed records.
    size : int
        Declared uncompressed size [bytes]; the output is never longer.

    Raises
    ------
    ChunkDataError
        Unknown compression, a declared size the data cannot hold (before inflating),
        corrupt data, or an output of another size than declared.
    """
    most = most_output(compression, len(data))
    if most < 0:
        raise ChunkDataError(f"unknown compression {compression!r}")
    if size > most:
        raise ChunkDataError(f"it declares {size} bytes uncompressed, more than {len(data)} bytes of "
                             f"{compression or 'uncompressed'} data can hold ({most})")
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        try:
            out = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True).read(size + 1)
        except zstandard.ZstdError as exc:
            raise ChunkDataError(f"corrupt zstd data ({exc})") from None
    elif compression == "lz4":
        import lz4.frame

        try:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
        except RuntimeError as exc:
            raise ChunkDataError(f"corrupt lz4 data ({exc})") from None
    if len(out) != size:
        more = "more than" if len(out) > size else f"{len(out)} bytes, not"
        raise ChunkDataError(f"the data decompresses to {more} the declared {size} bytes")
    return out

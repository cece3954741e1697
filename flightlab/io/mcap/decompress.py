"""Bounded chunk decompression: never more output than the chunk declares.

A chunk declares its uncompressed size; the data is stream-decompressed with that size as
the limit (plus one byte, to notice data that expands further), so corrupt or hostile data
costs at most the declared size in memory, and the caller bounds the declared size first.
"""
from __future__ import annotations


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
        Unknown compression, corrupt data, or an output of another size than declared.
    """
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
    else:
        raise ChunkDataError(f"unknown compression {compression!r}")
    if len(out) != size:
        more = "more than" if len(out) > size else f"{len(out)} bytes, not"
        raise ChunkDataError(f"the data decompresses to {more} the declared {size} bytes")
    return out

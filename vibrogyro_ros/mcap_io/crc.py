"""CRC-32 of a concatenation from the CRCs of its parts (zlib's ``crc32_combine``).

Python's :mod:`zlib` has no ``crc32_combine``; the recorder needs it so that each large
message is read once for its chunk's CRC and the data section's CRC is combined from it
rather than computed over the same bytes again. The operator "append n zero bytes" on a
CRC register is a 32×32 matrix over GF(2); the matrices for 2^k zero bytes are computed once.
"""

from __future__ import annotations

#: The reflected CRC-32 polynomial (zlib, MCAP).
_POLY = 0xEDB88320


def _times(mat: list[int], vec: int) -> int:
    """Matrix (32 columns as ints) times vector over GF(2)."""
    out = 0
    i = 0
    while vec:
        if vec & 1:
            out ^= mat[i]
        vec >>= 1
        i += 1
    return out


def _square(mat: list[int]) -> list[int]:
    return [_times(mat, mat[n]) for n in range(32)]


def _zero_byte_operators(count: int = 64) -> list[list[int]]:
    """Operators for 2^k zero bytes, k = 0 … count-1."""
    one_bit = [_POLY] + [1 << n for n in range(31)]
    op = _square(_square(_square(one_bit)))  # 8 zero bits: one byte
    ops = []
    for _ in range(count):
        ops.append(op)
        op = _square(op)
    return ops


_OPS = _zero_byte_operators()


def crc32_combine(crc1: int, crc2: int, len2: int) -> int:
    """``zlib.crc32(a + b)`` from ``crc1 = zlib.crc32(a)``, ``crc2 = zlib.crc32(b)``, ``len(b)``."""
    k = 0
    while len2:
        if len2 & 1:
            crc1 = _times(_OPS[k], crc1)
        len2 >>= 1
        k += 1
    return crc1 ^ crc2

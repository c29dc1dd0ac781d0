"""Seeded, bounded mutations of log byte streams (SD files and serial captures).

Each mutator takes (rng, data) and returns (new_data, kind, forged) where `forged` says
that the mutation re-computed a block CRC (a block that is internally consistent but
was never written by the firmware: the reader may accept it, so the "no corrupted
sample" oracle only applies to the other blocks). Output length is bounded by
MAX_GROWTH bytes over the input so no case can blow up.
"""

from __future__ import annotations

import struct
import zlib

BLOCK = 512
CRC_AT = 508
MAX_GROWTH = 4 * BLOCK

TEXT_LINES = (
    b"ok started\n",
    b"err unknown command\n",
    b"warn eeprom invalid, defaults\n",
    b"# sensor mag lost\n",
    b"\n",
    b"\r\n",
    b"ok " + b"x" * 200 + b"\n",
)


def _crc_fix(buf: bytearray, off: int) -> None:
    if off + BLOCK <= len(buf):
        struct.pack_into("<I", buf, off + CRC_AT, zlib.crc32(bytes(buf[off : off + CRC_AT])) & 0xFFFFFFFF)


def m_bitflip(rng, d):
    b = bytearray(d)
    if not b:
        return bytes(b), "bitflip", False
    for _ in range(int(rng.integers(1, 9))):
        i = int(rng.integers(0, len(b)))
        b[i] ^= 1 << int(rng.integers(0, 8))
    return bytes(b), "bitflip", False


def m_byterun(rng, d):
    b = bytearray(d)
    if not b:
        return bytes(b), "byterun", False
    i = int(rng.integers(0, len(b)))
    n = int(rng.integers(1, 64))
    fill = int(rng.choice([0x00, 0xFF, -1]))
    for k in range(i, min(len(b), i + n)):
        b[k] = int(rng.integers(0, 256)) if fill < 0 else fill
    return bytes(b), "byterun", False


def m_truncate(rng, d):
    n = int(rng.integers(0, len(d) + 1))
    return d[:n], "truncate", False


def m_truncate_block(rng, d):
    """Cut at a block boundary +- a few bytes (the typical power-cut tear)."""
    nb = max(1, len(d) // BLOCK)
    n = int(rng.integers(0, nb + 1)) * BLOCK + int(rng.integers(-3, 4))
    n = max(0, min(len(d), n))
    return d[:n], "truncate-block", False


def m_erased_tail(rng, d):
    """SD preallocated file: valid prefix, then erased (0x00 or 0xFF) blocks, maybe a torn one."""
    nb = max(1, len(d) // BLOCK)
    keep = int(rng.integers(1, nb + 1)) * BLOCK
    fill = bytes([int(rng.choice([0x00, 0xFF]))])
    tail = fill * (BLOCK * int(rng.integers(1, 4)))
    if rng.random() < 0.5 and keep < len(d):  # a torn block: first part written, rest erased
        cut = int(rng.integers(1, BLOCK))
        tail = d[keep : keep + cut] + fill * (BLOCK - cut) + tail
    return d[:keep] + tail, "erased-tail", False


def m_insert_garbage(rng, d):
    i = int(rng.integers(0, len(d) + 1))
    r = rng.random()
    if r < 0.3:
        g = rng.integers(0, 256, int(rng.integers(1, 300)), dtype="uint8").tobytes()
    elif r < 0.6:
        g = b"".join(TEXT_LINES[int(k)] for k in rng.integers(0, len(TEXT_LINES), int(rng.integers(1, 4))))
    elif r < 0.8 and len(d) >= BLOCK * 2:  # a fragment of a real block (partial magic + header)
        s = int(rng.integers(1, len(d) // BLOCK)) * BLOCK
        g = d[s : s + int(rng.integers(4, BLOCK))]
    else:
        g = bytes([int(rng.choice([0x00, 0xFF]))]) * int(rng.integers(1, BLOCK))
    return d[:i] + g + d[i:], "insert-garbage", False


def m_delete(rng, d):
    if not d:
        return d, "delete", False
    i = int(rng.integers(0, len(d)))
    n = int(rng.integers(1, 2 * BLOCK))
    return d[:i] + d[i + n :], "delete", False


def m_duplicate_block(rng, d):
    nb = len(d) // BLOCK
    if nb < 2:
        return d, "duplicate-block", False
    s = int(rng.integers(1, nb)) * BLOCK
    at = int(rng.integers(1, nb + 1)) * BLOCK
    return d[:at] + d[s : s + BLOCK] + d[at:], "duplicate-block", False


def m_swap_blocks(rng, d):
    nb = len(d) // BLOCK
    if nb < 3:
        return d, "swap-blocks", False
    i, j = sorted(int(x) for x in rng.choice(range(1, nb), 2, replace=False))
    b = bytearray(d)
    bi, bj = bytes(b[i * BLOCK : (i + 1) * BLOCK]), bytes(b[j * BLOCK : (j + 1) * BLOCK])
    b[i * BLOCK : (i + 1) * BLOCK], b[j * BLOCK : (j + 1) * BLOCK] = bj, bi
    return bytes(b), "swap-blocks", False


def m_zero_block(rng, d):
    nb = len(d) // BLOCK
    if nb < 1:
        return d, "zero-block", False
    i = int(rng.integers(0, nb))
    fill = bytes([int(rng.choice([0x00, 0xFF]))]) * BLOCK
    return d[: i * BLOCK] + fill + d[(i + 1) * BLOCK :], "zero-block", False


def m_forge_field(rng, d):
    """Change a block-header / header-block field to an extreme value AND fix the CRC."""
    nb = len(d) // BLOCK
    if nb < 1:
        return d, "forge-field", True
    i = int(rng.integers(0, nb))
    b = bytearray(d)
    off = i * BLOCK + int(rng.integers(0, 40 if i else CRC_AT))
    width = int(rng.choice([1, 2, 4]))
    off = min(off, i * BLOCK + CRC_AT - width)
    val = int(
        rng.choice(
            [
                0,
                1,
                0x7F,
                0x80,
                0xFF,
                0x7FFF,
                0x8000,
                0xFFFF,
                0x7FFFFFFF,
                0x80000000,
                0xFFFFFFFF,
                int(rng.integers(0, 2**32)),
            ]
        )
    )
    b[off : off + width] = (val & ((1 << (8 * width)) - 1)).to_bytes(width, "little")
    _crc_fix(b, i * BLOCK)
    return bytes(b), "forge-field", True


def m_forge_random_block(rng, d):
    """A block of random bytes with the right magic (copied) and a valid CRC."""
    nb = len(d) // BLOCK
    if nb < 2:
        return d, "forge-block", True
    i = int(rng.integers(1, nb))
    b = bytearray(d)
    rnd = rng.integers(0, 256, BLOCK, dtype="uint8").tobytes()
    keep = int(rng.integers(4, 28))  # keep magic and some header fields
    b[i * BLOCK + keep : (i + 1) * BLOCK] = rnd[keep:]
    _crc_fix(b, i * BLOCK)
    return bytes(b), "forge-block", True


MUTATORS = (
    m_bitflip,
    m_byterun,
    m_truncate,
    m_truncate_block,
    m_erased_tail,
    m_insert_garbage,
    m_delete,
    m_duplicate_block,
    m_swap_blocks,
    m_zero_block,
    m_forge_field,
    m_forge_random_block,
)


def mutate(rng, data: bytes, max_ops: int = 3):
    """Apply 1..max_ops random mutators. Returns (bytes, kinds list, forged flag).

    Growth is bounded: each mutator adds at most MAX_GROWTH bytes."""
    kinds, forged = [], False
    n = int(rng.integers(1, max_ops + 1))
    for _ in range(n):
        m = MUTATORS[int(rng.integers(0, len(MUTATORS)))]
        data, kind, f = m(rng, data)
        kinds.append(kind)
        forged = forged or f
    return data, kinds, forged


def intact_blocks(original_blocks, data: bytes):
    """Indices of original blocks whose exact bytes still occur in `data`."""
    return [k for k, blk in enumerate(original_blocks) if data.find(blk) >= 0]

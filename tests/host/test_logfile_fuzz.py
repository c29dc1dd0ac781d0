"""Property tests (hypothesis): mutated, truncated and spliced logs never crash the reader,
never yield a record that was not written, and never lose a block that is intact."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from strapdown.errors import LogFormatError
from strapdown.log import Log
from strapdown.log import format as lf
from strapdown.log import writer as lw

B = lf.BLOCK_SIZE
RECS = lw.make_records(120, seed=11)
GOOD = lw.make_log(RECS, run_number=3)
NBLK = len(GOOD) // B

SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def check(data: bytes):
    try:
        log = Log.from_bytes(data)
    except LogFormatError:
        return None
    # Every decoded record is one that was written, at its own sample index.
    idx = log.sample_index
    assert ((idx >= 0) & (idx < len(RECS))).all()
    np.testing.assert_array_equal(log.records, RECS[idx])
    assert len(np.unique(idx)) == len(idx)
    return log


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), min_size=1, max_size=20))
def test_byte_mutations(muts):
    d = bytearray(GOOD)
    for pos, val in muts:
        d[pos] = val
    log = check(bytes(d))
    touched = {pos // B for pos, val in muts if GOOD[pos] != val}
    intact = [k for k in range(1, NBLK) if k not in touched]
    if log is not None and 0 not in touched:
        # Every untouched data block is decoded.
        assert set((log.blocks["offset"] // B).tolist()) >= set(intact)


@SETTINGS
@given(st.integers(0, len(GOOD)))
def test_truncation(cut):
    log = check(GOOD[:cut])
    if cut >= B:
        assert log is not None and log.integrity.valid_blocks == cut // B - 1


@SETTINGS
@given(st.lists(st.tuples(st.integers(0, NBLK - 1), st.binary(max_size=40)), max_size=12))
def test_serial_splices_keep_every_block(chunks):
    """Blocks in order with arbitrary bytes between them (a capture): all blocks are found
    unless the inserted bytes themselves contain a valid block (they cannot, < 512 bytes)."""
    ins = {}
    for k, junk in chunks:
        ins.setdefault(k, b"")
        ins[k] += junk
    parts = []
    for k in range(NBLK):
        parts.append(ins.get(k, b""))
        parts.append(GOOD[k * B : (k + 1) * B])
    log = check(b"".join(parts))
    assert log is not None
    assert log.integrity.valid_blocks == NBLK - 1
    np.testing.assert_array_equal(log.records, RECS)

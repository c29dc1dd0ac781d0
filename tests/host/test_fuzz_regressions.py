"""Minimal inputs for the decoder failures the fuzz campaign found, so each
one is named and reproducible without the fuzzer. Each builds its input from a clean
log made with strapdown.log.writer."""

import numpy as np

from strapdown.log import Log  # noqa: E402
from strapdown.log import writer as logwriter


def _log(n=60, **kw):
    return logwriter.make_log(logwriter.make_records(n, seed=3), **kw)


def _samples(log):
    return set(log.sample_index.tolist())


# Reader failures (strapdown/log/reader.py) the fuzz campaign found, fixed in the reader;
# kept as regression tests.


def test_damaged_header_does_not_discard_intact_data_blocks():
    # bytes lost inside the header block (a serial capture that dropped bytes): the
    # header is gone, every data block is intact and must still be recovered
    data = _log()
    cut = data[:20] + data[220:]  # the run number (header bytes 24..27) is garbage now
    log = Log.from_bytes(cut)
    assert _samples(log) == set(range(60)), log.integrity.summary()


def test_damaged_header_never_divides_by_zero():
    data = bytearray(_log())
    data[40:120] = b"\x00" * 80  # scale factors of the header zeroed, CRC now bad
    log = Log.from_bytes(bytes(data))
    with np.errstate(all="raise"):
        try:
            _ = (log.accel_mps2, log.gyro_dps)
        except Exception as exc:  # noqa: BLE001
            assert type(exc).__name__ == "LogFormatError", f"{type(exc).__name__}: {exc}"


def test_shifted_last_block_after_a_torn_block_is_recovered():
    # a serial capture lost bytes inside one block; the next (last) block arrives whole
    # at a non-aligned offset and must be recovered
    data = _log(n=60)
    k = 5  # data block 5 of 6 torn, block 6 shifted
    torn = data[: 512 * k + 300] + data[512 * (k + 1) :]
    log = Log.from_bytes(torn)
    whole = set(range(0, 10 * (k - 1))) | set(range(10 * k, 60))
    assert whole <= _samples(log), log.integrity.summary()

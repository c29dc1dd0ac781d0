"""Structure-aware fuzzing (strapdown_tools.reliability.fuzz_structure), fast variant: damage that
keeps every CRC valid, stale-run splices, cuts at block boundaries, header swaps. For every
damaged input every sample the reader presents equals the original one with its index."""

import pytest

from strapdown_tools.reliability import fuzz_structure as fs


@pytest.mark.parametrize("cls", fs.NAMES)
def test_structure_fuzz_short(cls, tmp_path):
    st = fs.run_class(cls, 150, seed=23, fail_dir=str(tmp_path))
    assert st["cases"] == 150
    assert st["unhandled"] == 0, st["failures"]
    assert st["wrong"] == 0, st["failures"]
    assert st["clean_despite_damage"] == 0, st["failures"]
    if cls != "fuzz-header-swap":
        assert st["presented"] > 0  # the oracle looked at samples


def test_the_oracle_catches_a_wrong_sample():
    """A test that cannot fail is a defect: a forged sample value must be caught."""
    import struct
    import zlib

    data = fs.make_base("base", 3, 2)
    orig = fs.Original(data)
    b = bytearray(data)
    b[512 + 28] ^= 1  # accel x of the first record
    struct.pack_into("<I", b, 512 + 508, zlib.crc32(bytes(b[512:1020])))
    assert fs.check(orig, bytes(b), must_not_be_clean=False)["wrong"] == 1


def test_1_1_stale_tail_of_the_same_run_number_is_rejected_by_structure():
    new = fs.make_base("new", 5, 1, n=60, gap=None, end=False)
    old = fs.make_base("old", 6, 1, n=200, gap=None, t0_us=1_250_000)
    data = new + old[len(new) :]
    from strapdown.log import Log

    log = Log.from_bytes(data)
    assert len(log.records) == 60 and log.integrity.stale_tail_blocks == (len(old) - len(new)) // 512
    assert log.integrity.verdict() == "WARN"

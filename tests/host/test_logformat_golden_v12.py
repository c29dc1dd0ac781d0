"""Golden file of format 1.2 (run identity): tests/data/golden_v12.bin, written by the
host writer (strapdown.log.writer) from golden_v12.json and checked here against the
spec (docs/log-format.md §3-4) by bytes computed by hand. The firmware's C builder
(sd_log) is checked against the same file by the native tests.
Regenerate after an intended change: STRAPDOWN_GOLDEN_REGEN=1 pytest this file."""

import json
import os
import pathlib
import struct
import zlib

import numpy as np
from hostlog_util import golden_data_blocks, golden_header_block, golden_records

import strapdown
from strapdown.log import format as lf
from strapdown.log import writer

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
BIN = DATA / "golden_v12.bin"
JSON = DATA / "golden_v12.json"
EXP = json.loads(JSON.read_text())


def build() -> bytes:
    e = EXP["header"]
    blob = lf.encode_settings(EXP["settings"])
    hdr = golden_header_block(e, blob, "run_id", "boot_count")
    recs = golden_records(EXP["records"])
    return b"".join([hdr] + golden_data_blocks(EXP["blocks"], recs, "status_flags", "run_id"))


def test_golden_v12_is_what_the_writer_builds():
    data = build()
    if os.environ.get("STRAPDOWN_GOLDEN_REGEN"):
        BIN.write_bytes(data)
    assert BIN.read_bytes() == data
    assert zlib.crc32(data) == EXP["file_crc32"]


def test_golden_v12_bytes_by_hand():
    d = BIN.read_bytes()
    assert len(d) == 4 * 512
    assert d[0:4] == b"SDLH" and d[4] == 1 and d[5] == 2  # version 1.2
    assert d[194:196] == b"\0\0"  # reserved
    assert d[196:200] == bytes([0x7B, 0x18, 0xA5, 0x35])  # run_id 0x35A5187B, little-endian
    assert d[200:204] == bytes([7, 0, 0, 0])  # boot_count 7
    assert d[204:508] == bytes(304)
    for k in range(4):
        blk = d[512 * k : 512 * (k + 1)]
        assert blk[508:512] == struct.pack("<I", zlib.crc32(blk[:508]))
    b1, b2, b3 = (d[512 * k : 512 * (k + 1)] for k in (1, 2, 3))
    for b in (b1, b2, b3):
        assert b[:4] == b"SDLD" and b[24:28] == bytes([0x7B, 0x18, 0xA5, 0x35])  # run_id in every block
    assert b1[18:20] == bytes([0x00, 0x00])
    # block 2: baro_missing (4) | fifo_overflow (16) = 0x14; cumulative overflow count 1 in bits 8..15
    assert b2[18:20] == bytes([0x14, 0x01])
    # block 3 (END, 4 records): no flag this block, the count stays 1
    assert b3[16] == 4 and b3[17] == 2 and b3[18:20] == bytes([0x00, 0x01])


def test_golden_v12_decodes():
    log = strapdown.read_log(BIN)
    rep = log.integrity
    assert log.header.format_version == (1, 2) and log.header.run_id == 0x35A5187B
    assert log.header.boot_count == 7 and log.header.errors == []
    assert rep.identity == {"kind": "run_id", "value": 0x35A5187B} and rep.foreign_blocks == 0
    assert rep.fifo_overflows == 1 and rep.lost_samples == 5 and rep.stopped_cleanly
    np.testing.assert_array_equal(log.blocks["status"], [b["status_flags"] for b in EXP["blocks"]])
    np.testing.assert_array_equal(log.blocks["fifo_overflows"], [b["fifo_overflows"] for b in EXP["blocks"]])
    np.testing.assert_array_equal(log.blocks["run_id"], [b["run_id"] for b in EXP["blocks"]])
    assert len(log.records) == len(EXP["records"])
    np.testing.assert_array_equal(log.sample_index, [r["sample_index"] for r in EXP["records"]])


def test_foreign_block_of_another_run_id_is_rejected_whatever_its_sequence():
    d = bytearray(BIN.read_bytes())
    other = bytearray(d[1024:1536])
    other[24:28] = struct.pack("<I", 0xA5C3F00E)  # same seq / index, another run
    other[508:512] = struct.pack("<I", zlib.crc32(bytes(other[:508])))
    log = strapdown.log.Log.from_bytes(bytes(d[:1024] + other + d[1536:]))
    assert log.integrity.foreign_blocks == 1 and len(log.records) == len(EXP["records"]) - 10
    assert log.integrity.verdict() == "FAIL"


def test_fifo_count_unwraps_across_256():
    r = writer.make_records(40)
    h = writer.header_block(version=(1, 2), run_id=7)
    blocks = [
        writer.data_block(
            r[i * 10 : (i + 1) * 10],
            seq=i,
            first_sample_index=i * 10,
            mcu_time_us=i * 40000,
            run_id=7,
            fifo_overflows=c,
        )
        for i, c in enumerate((250, 255, 3, 4))
    ]
    log = strapdown.log.Log.from_bytes(h + b"".join(blocks))
    # 250, 255, 259 (3 + 256), 260: the reader takes consecutive blocks < 256 overflows apart
    assert log.blocks["fifo_overflows"].tolist() == [250, 255, 259, 260]


def test_headerless_12_file_takes_the_first_blocks_identity():
    d = BIN.read_bytes()
    log = strapdown.log.Log.from_bytes(d[512:])
    assert log.integrity.header_missing and log.integrity.identity["value"] == 0x35A5187B
    assert len(log.records) == len(EXP["records"])

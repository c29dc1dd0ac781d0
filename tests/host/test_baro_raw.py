"""Log format minor 1: the firmware logs the BMP180's raw UP / UT and the reader applies the
datasheet §3.5 integer compensation with the core's own code (sd_bmp180_compensate)."""

import numpy as np
import pytest

from strapdown import core
from strapdown.log import Log
from strapdown.log import format as lf
from strapdown.log import writer as lw

# BMP180 datasheet §3.5 worked example: calibration, UT, UP (oss 0) -> 15.0 degC, 69964 Pa
CALIB = (408, -72, -14383, 32741, 32757, 23153, 6190, 4, -32768, -8711, 2868)
UT, UP = 27898, 23843


def test_core_batch_reproduces_the_datasheet_example():
    t, p = core.bmp180_compensate(CALIB, 0, [UT], [UP])
    assert int(t[0]) == 150 and int(p[0]) == 69964


def _log(minor, pa, t10, flags):
    rec = lw.make_records(20, seed=3)
    rec["baro_pa"] = pa
    rec["baro_temp_c10"] = t10
    rec["flags"] = flags
    hdr = lw.header_block(bmp180_calib=[w & 0xFFFF for w in CALIB], baro_oss=0, version=(1, minor))
    return Log.from_bytes(lw.make_log(rec, header=hdr))


def test_reader_compensates_raw_minor1_logs():
    ut_as_i16 = np.int16(np.uint16(UT).view(np.int16))
    log = _log(1, UP, ut_as_i16, lf.REC_BARO_VALID | lf.REC_BARO_FRESH)
    assert log.header.format_version == (1, 1)
    assert np.all(log.baro_pa == 69964.0)
    assert np.allclose(log.baro_temp_c, 15.0)


def test_ut_above_32767_is_read_unsigned():
    ut = 40000  # a hot sensor: UT > int16 range
    t_ref, p_ref = core.bmp180_compensate(CALIB, 0, [ut], [UP])
    log = _log(1, UP, np.uint16(ut).view(np.int16), lf.REC_BARO_VALID)
    assert log.baro_temp_c[0] == pytest.approx(t_ref[0] / 10.0)
    assert log.baro_pa[0] == float(p_ref[0])


def test_minor0_logs_keep_compensated_values_and_invalid_is_nan():
    log = _log(0, 101325, 215, lf.REC_BARO_VALID)
    assert np.all(log.baro_pa == 101325.0) and np.allclose(log.baro_temp_c, 21.5)
    log1 = _log(1, UP, 100, 0)  # no valid reading yet
    assert np.isnan(log1.baro_pa).all() and np.isnan(log1.baro_temp_c).all()

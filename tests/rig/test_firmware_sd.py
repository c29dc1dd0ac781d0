"""SD end to end (SD build: SdFat's SdSpiCard + the core's sd_fat32): one preallocated file
per run, lossless through a 250 ms card stall, every block recoverable. Needs the
git-ignored SdFat copy and build/firmware/strapdown-sd.elf (`make firmware-sd`); skipped
with the reason otherwise. The backend alone (storage_sdfat.cpp in a small check
firmware: numbering, fsck-clean files, stall, write error, power cuts, not FAT32) is
tested on the rig by tests/rig/test_rig_sd.py::test_sd_backend_*."""
import pytest

from test_firmware_helpers import FW_SD_ELF, SDFAT_DIR, read, run


def _need_sd_build():
    if not SDFAT_DIR.is_dir():
        pytest.skip(f"SdFat not installed ({SDFAT_DIR} absent; see DEVELOPERS.md)")
    if not FW_SD_ELF.is_file():
        pytest.skip(f"{FW_SD_ELF} missing: `make firmware-sd` did not produce it "
                    "(the SD image does not fit the UNO's flash yet: docs/budgets.md, "
                    "docs/firmware.md \"SD backend\")")


def test_sd_run_survives_a_250ms_stall(tmp_path):
    _need_sd_build()
    res = run(tmp_path, "sd", "static", seconds=4.0, firmware=FW_SD_ELF, sd=True,
              faults=["sd-stall@2.0+250"])
    log = read(res)
    assert res.summary.get("sd_log") or str(res.log_path).endswith(".BIN")
    assert log.integrity.lost_samples == 0 and log.integrity.bad_blocks == []
    assert res.rig_report["sd"]["stalls_applied"] >= 1

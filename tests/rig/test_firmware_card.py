"""What the SD image says about the card it finds (docs/firmware.md "Card"): one `# card: ...`
line on serial and a LED code of n flashes per 4.2 s, for a good card, no card, FAT16, exFAT,
FAT32 with clusters below 8 KiB, a full card and an unreadable one. The card images are
built here: mkfs.vfat (FAT16, FAT32), an exFAT volume behind an MBR as the SD Association's
formatter lays out an SDXC card (by mkfs.exfat, and as a bare exFAT boot sector), an erased
card, a FAT32 whose free clusters are all marked bad (full). Needs the SdFat copy; skipped with the reason otherwise."""

import shutil
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from test_firmware_helpers import FW_SD_ELF, SDFAT_DIR, run, text_lines

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))
import rigtools as rt  # noqa: E402

F_CPU = 16e6
CYCLE_S = 64 * 65536e-6  # main.cpp: LED codes repeat every 64 steps of 65.5 ms (4.19 s)
ADVICE = ", format FAT32 32K clusters"


@pytest.fixture(autouse=True)
def _need_sd_build():
    if not SDFAT_DIR.is_dir():
        pytest.skip(f"SdFat not installed ({SDFAT_DIR} absent; see docs/firmware.md 'SD backend')")
    if not FW_SD_ELF.is_file():
        pytest.skip(f"{FW_SD_ELF} missing: run `make firmware-sd`")
    if not shutil.which("mkfs.vfat"):
        pytest.skip("needs mkfs.vfat (dosfstools)")


def _sparse(path, mib):
    with open(path, "wb") as fh:
        fh.truncate(mib << 20)
    return path


def _mkfs(path, mib, *args):
    _sparse(path, mib)
    subprocess.run(["mkfs.vfat", *args, str(path)], check=True, capture_output=True)
    return path


def _exfat(path, mkfs=True):
    """MBR, partition 1 of type 0x07 at LBA 2048, exFAT volume there: made by mkfs.exfat
    (exfatprogs), or (mkfs=False) only the boot sector fields an exFAT volume starts with."""
    mib = 256
    _sparse(path, mib)
    part_lba, sectors = 2048, (mib << 11) - 2048
    if mkfs:
        if not shutil.which("mkfs.exfat"):
            pytest.skip("needs mkfs.exfat (exfatprogs, .ci/setup.sh)")
        vol = _sparse(path.with_suffix(".vol"), mib - 1)
        subprocess.run(["mkfs.exfat", str(vol)], check=True, capture_output=True)
        boot = vol.read_bytes()[:512]
    else:
        b = bytearray(512)
        b[0:3] = b"\xeb\x76\x90"
        b[3:11] = b"EXFAT   "
        struct.pack_into(
            "<QQIIIIIIHHBBBB",
            b,
            64,
            part_lba,
            sectors,
            128,
            256,
            1024,
            (sectors - 1024) // 64,
            4,
            0x12345678,
            0x0100,
            0,
            9,
            6,
            1,
            0x80,
        )
        b[510:512] = b"\x55\xaa"
        boot = bytes(b)
    with open(path, "r+b") as fh:
        mbr = bytearray(512)
        struct.pack_into("<B3xBxxxII", mbr, 446, 0, 0x07, part_lba, sectors)
        mbr[510:512] = b"\x55\xaa"
        fh.write(mbr)
        fh.seek(part_lba * 512)
        fh.write(boot)
    return path


def _fat32_full(path):
    """FAT32 (32 KiB clusters) whose every free cluster is marked bad (0x0FFFFFF7): no
    contiguous 1 MiB for a log file."""
    from strapdown.sim.runner import make_sd_image

    img = make_sd_image(path)
    with open(img, "r+b") as fh:
        bpb = fh.read(512)
        reserved, n_fats = struct.unpack_from("<HB", bpb, 14)
        total, fat_sz = struct.unpack_from("<II", bpb, 32)
        spc = bpb[13]
        clusters = (total - reserved - n_fats * fat_sz) // spc
        entries = bytearray(struct.pack("<I", 0x0FFFFFF7) * (clusters + 2))
        for k in range(n_fats):
            fh.seek((reserved + k * fat_sz) * 512)
            head = bytearray(fh.read(12))  # media, reserved, root directory's end of chain
            entries[:12] = head
            fh.seek((reserved + k * fat_sz) * 512)
            fh.write(entries)
    return img


def _card_run(tmp_path, name, image, lines=((0.5, "version"),), seconds=8.6):
    uart = tmp_path / f"{name}-uart.txt"
    uart.write_text("".join(f"@{t:g} {c}\n" for t, c in lines))
    opts = {"sd_image": str(image)} if image else {}
    res = run(tmp_path, name, "static", seconds=seconds, firmware=FW_SD_ELF, uart_in=str(uart), **opts)
    card = [l for l in text_lines(res) if l.startswith("# card: ")]
    pins = rt.read_pins(Path(res.out_dir) / "pins.bin")
    rises = [c / F_CPU for c in rt.edges(pins, 7, 1) if CYCLE_S <= c / F_CPU < 2 * CYCLE_S]
    return res, card, rises


CASES = {  # name: (card image builder, `# card:` line, LED flashes per 4.2 s)
    "none": (None, "# card: none, insert one", 1),
    "fat16": (lambda p: _mkfs(p, 512, "-F", "16"), "# card: FAT16" + ADVICE, 3),
    "exfat": (_exfat, "# card: exFAT" + ADVICE, 4),
    "exfat_boot_sector": (lambda p: _exfat(p, mkfs=False), "# card: exFAT" + ADVICE, 4),
    "2k_clusters": (lambda p: _mkfs(p, 512, "-F", "32", "-s", "4"), "# card: clusters < 8K" + ADVICE, 5),
    "erased": (lambda p: _sparse(p, 64), "# card: error 03" + ADVICE, 6),  # no 0x55AA signature
}


@pytest.mark.parametrize("name", list(CASES))
def test_each_card_fault_has_its_message_and_led_code(tmp_path, name):
    build, line, flashes = CASES[name]
    image = build(tmp_path / f"{name}.img") if build else None
    res, card, rises = _card_run(tmp_path, name, image)
    assert card and card[0] == line, card  # at boot, before any run
    assert len(rises) == flashes, rises
    # n flashes 262 ms apart at the start of the cycle, then dark
    assert all(abs(b - a - 0.262) < 0.01 for a, b in zip(rises, rises[1:])), rises
    assert res.log_path is None  # no run began (autostart cancelled)


def test_full_card_is_reported_at_the_start_and_the_run_goes_to_serial(tmp_path):
    img = _fat32_full(tmp_path / "full.img")
    res, card, rises = _card_run(tmp_path, "full", img, lines=((0.5, "start"),))
    assert card == ["# card: ok", "# card: full, delete logs"], card  # boot, then the start
    assert len(rises) == 2, rises
    log = __import__("strapdown").read_log(res.log_path)
    assert log.header.storage_backend == "serial" and len(log.records) > 500


def test_good_card_says_ok_and_the_led_is_steady(tmp_path):
    from strapdown.sim.runner import make_sd_image

    res, card, rises = _card_run(tmp_path, "ok", make_sd_image(tmp_path / "ok.img"))
    assert card == ["# card: ok"]
    assert rises == [] and res.rig_report["stages"]["led"]["level_end"] == 1


def test_8k_clusters_are_accepted(tmp_path):
    # the threshold (sd_fat32.h SD_FAT32_MIN_CLUSTER_LOG2): 8 KiB is the smallest cluster used
    img = _mkfs(tmp_path / "8k.img", 1024, "-F", "32", "-s", "16")
    res, card, _ = _card_run(tmp_path, "8k", img, lines=((0.05, "start"), (3.0, "stop")), seconds=4.0)
    assert card == ["# card: ok"]
    log = __import__("strapdown").read_log(res.log_path)
    assert log.header.storage_backend == "sd" and log.integrity.stopped_cleanly

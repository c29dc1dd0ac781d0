"""Virtual rig: SD card in SPI mode (SD Physical Layer Simplified Spec ch. 7) exercised
by the probe firmware's raw SPI driver; results checked in the image file."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))
import rigtools as rt  # noqa: E402
from test_firmware_helpers import fsck_clean  # noqa: E402

BLOCKS = (100, 200, 201, 202, 203)


@pytest.fixture(scope="module", autouse=True)
def built():
    rt.ensure_built()


@pytest.fixture(scope="module")
def rigin(tmp_path_factory):
    return rt.constant_rigin(tmp_path_factory.mktemp("in") / "s.rigin")


def block(img, n):
    with open(img, "rb") as f:
        f.seek(n * 512)
        return f.read(512)


def sd_run(tmp_path, rigin, *args, name="o", size=8 << 20):
    img = rt.make_image(tmp_path / f"{name}.img", size)
    run = rt.run_rig(tmp_path / name, rigin, "--sd-image", img, "--mag", "none", *args)
    return run, img


def test_init_sequence_and_registers(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin)
    p = run.probe()
    assert p["SD_CMD0"] == ["01"]  # idle
    assert p["SD_CMD8"] == ["01", "01aa"]  # R7 echoes voltage + check pattern
    assert p["SD_ACMD41"] == ["00", "2"]  # ready on the second ACMD41
    assert p["SD_OCR"] == ["00", "c0ff8000"]  # powered up, CCS = 1 (SDHC)
    assert p["SD_CRC_ON"] == ["00"]
    r1, err, csd0, blocks = p["SD_CSD"]
    assert (r1, err, csd0) == ("00", "0", "40")  # CSD version 2.0, data CRC16 good
    assert int(blocks) == (8 << 20) // 512  # capacity from the image size
    assert p["SD_CID"][:2] == ["00", "0"]
    assert p["SD_BADCRC"] == ["08"]  # com CRC error with CRC mode on
    assert p["SD_CMD13"] == ["00", "00"]
    cmds = run.report["sd"]["commands"]
    for c in (
        "CMD0",
        "CMD8",
        "CMD9",
        "CMD10",
        "CMD12",
        "CMD13",
        "CMD17",
        "CMD18",
        "CMD24",
        "CMD25",
        "CMD55",
        "ACMD41",
        "ACMD23",
        "CMD58",
        "CMD59",
    ):
        assert cmds.get(c, 0) >= 1, c


def test_single_and_multi_block_write_reach_the_image(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin)
    p = run.probe()
    assert p["SD_W1"][:2] == ["00", "05"]  # R1 ok, data accepted
    assert p["SD_R1"] == ["00", "0", "1"]  # read back equal, CRC16 good
    w4 = p["SD_W4"]
    assert w4[0] == "00" and [x.split("/")[0] for x in w4[1:5]] == ["05"] * 4
    assert p["SD_R4"] == ["00", "00", "1"]  # CMD18 + CMD12 read back equal
    for n in BLOCKS:
        assert block(img, n) == rt.probe_fill(n), n
    assert run.report["sd"]["blocks_written"] == 5


def test_bad_data_crc_is_rejected_and_not_written(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin)
    assert run.probe()["SD_WBADCRC"] == ["00", "0b"]
    assert block(img, 300) == bytes(512)
    assert run.report["sd"]["crc_errors"] >= 2  # the bad command + the bad block


def test_address_beyond_capacity(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin, "--fault", "sd-full:2048")
    p = run.probe()
    assert int(p["SD_CSD"][3]) == 2048
    assert p["SD_RANGE"] == ["20"]  # R1 address error


def test_write_busy_time_follows_option(tmp_path, rigin):
    a, _ = sd_run(tmp_path, rigin, "--sd-busy-us", "500", name="a")
    b, _ = sd_run(tmp_path, rigin, "--sd-busy-us", "2000", name="b")
    ba, bb = int(a.probe()["SD_W1"][2]), int(b.probe()["SD_W1"][2])
    assert ba > 20 and abs(bb / ba - 4.0) < 0.2
    assert b.report["sd"]["busy_poll_bytes"] > a.report["sd"]["busy_poll_bytes"]


def test_stall_fault_extends_one_busy_period(tmp_path, rigin):
    a, _ = sd_run(tmp_path, rigin, name="a")
    s, img = sd_run(tmp_path, rigin, "--fault", "sd-stall@0+50", name="s")
    base, stalled = int(a.probe()["SD_W1"][2]), int(s.probe()["SD_W1"][2])
    assert stalled > 80 * base  # 50 ms instead of 0.5 ms
    w4 = [int(x.split("/")[1]) for x in s.probe()["SD_W4"][1:5]]
    assert max(w4) < 2 * base  # only one stall
    assert s.report["sd"]["stalls_applied"] == 1
    assert s.report["faults"][0]["applied"] == 1
    assert block(img, 100) == rt.probe_fill(100)


def test_write_error_fault(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin, "--fault", "sd-write-error@0")
    assert run.probe()["SD_W1"][1] == "0d"
    assert block(img, 100) == bytes(512)
    assert block(img, 200) == rt.probe_fill(200)  # only one block affected


def test_card_absent(tmp_path, rigin):
    run, img = sd_run(tmp_path, rigin, "--fault", "sd-absent")
    assert run.probe()["SD_CMD0"] == ["ff"]
    assert run.report["sd"]["present"] is False
    run = rt.run_rig(tmp_path / "n", rigin, "--sd", "none", "--mag", "none")
    assert run.probe()["SD_CMD0"] == ["ff"]


def test_card_removed_mid_run(tmp_path, rigin):
    full, _ = sd_run(tmp_path, rigin, name="f")
    pins = full.pins()
    sd_start = rt.edges(pins, 10, 0)[0] / rt.F_CPU  # CS first low = start of SD phase
    run, img = sd_run(tmp_path, rigin, "--fault", f"sd-remove@{sd_start:.6f}", name="r")
    assert run.probe()["SD_CMD0"] == ["ff"]
    assert run.report["sd"]["removed"] is True
    assert block(img, 100) == bytes(512)


def test_power_cut_never_leaves_a_partial_block(tmp_path, rigin):
    full, _ = sd_run(tmp_path, rigin, name="f")
    pins = full.pins()
    led = rt.edges(pins, 7, 1) + rt.edges(pins, 7, 0)
    led.sort()
    t0, t1 = led[1], led[2]  # LED toggles around probe_sd()
    seen_partial_sets = set()
    for k in range(1, 9):
        cut = t0 + (t1 - t0) * k // 9
        run, img = sd_run(tmp_path, rigin, "--fault", f"power-cut:{cut}", name=f"c{k}")
        assert run.report["end_reason"] == "power_cut"
        assert cut <= run.report["cycles"] <= cut + 4  # next instruction boundary
        written = []
        for n in BLOCKS:
            b = block(img, n)
            assert b in (bytes(512), rt.probe_fill(n)), f"partial block {n} at cut {cut}"
            written.append(b != bytes(512))
        # blocks are written in order: a prefix of (100, 200, ...)
        assert written == sorted(written, reverse=True)
        seen_partial_sets.add(sum(written))
    assert len(seen_partial_sets) >= 3  # the cuts hit different stages


SDFAT = Path(__file__).resolve().parents[2] / ".pio" / "libdeps" / "uno" / "SdFat"
SDFAT_ELF = rt.BUILD / "sdfat_check.elf"  # rig/fatcheck/sdfat_check.cpp, built by `make rig`


@pytest.mark.skipif(
    not SDFAT.is_dir(),
    reason="SdFat not installed in .pio/libdeps/uno/SdFat "
    "(PlatformIO registry unreachable here); see docs/firmware.md",
)
@pytest.mark.skipif(
    not shutil.which("mkfs.vfat") or not shutil.which("mtype"),
    reason="needs dosfstools (mkfs.vfat) and mtools (mtype)",
)
def test_sdfat_creates_file_on_fat32_image(tmp_path, rigin):
    assert SDFAT_ELF.exists(), "make rig did not build the SdFat check firmware"
    img = rt.make_image(tmp_path / "fat.img", 64 << 20)
    subprocess.run(["mkfs.vfat", "-F", "32", "-n", "RIGTEST", str(img)], check=True, capture_output=True)
    run = rt.run_rig(tmp_path / "o", rigin, "--sd-image", img, firmware=SDFAT_ELF, seconds=5)
    p = run.probe()
    assert "SDFAT_DONE" in p, run.lines
    assert p["SDFAT_FAT_TYPE"] == ["32"]
    assert p["SDFAT_FIRST"] == ["17", "strapdown", "line", "0"]  # "...0\r\n" = 17 chars
    text = subprocess.run(
        ["mtype", "-i", str(img), "::HELLO.TXT"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "MTOOLS_SKIP_CHECK": "1"},
    ).stdout
    assert text.splitlines() == [f"strapdown line {i}" for i in range(40)]


# ---- the firmware's SD backend (storage_sdfat.cpp: SdSpiCard + sd_fat32) on the rig ----
# tests/rig/sd_backend_check.cpp links the backend objects of `make firmware-sd` into a
# small check firmware (the adapter apart from the firmware loop; the whole SD image is
# tests/rig/test_firmware_sd.py): two runs of
# open_next / streamed blocks / close, results as "SDB_* hex" lines.
FW_BUILD = rt.ROOT / "build" / "firmware"
SD_CHECK_SRC = Path(__file__).resolve().parent / "sd_backend_check.cpp"
ARDUINO = Path("/usr/share/arduino/hardware/arduino/avr")
MT_ENV = {**os.environ, "MTOOLS_SKIP_CHECK": "1"}


@pytest.fixture(scope="module")
def sd_check_elf(tmp_path_factory):
    if not SDFAT.is_dir():
        pytest.skip(
            "SdFat not installed in .pio/libdeps/uno/SdFat (PlatformIO registry unreachable "
            "here); see docs/firmware.md"
        )
    for tool in ("mkfs.vfat", "fsck.fat", "mcopy", "avr-g++"):
        if not shutil.which(tool):
            pytest.skip(f"needs {tool} (dosfstools, mtools, gcc-avr)")
    objs = [FW_BUILD / "sd" / f for f in ("storage_sdfat.o", "uart.o", "clock.o", "core_sd_fat32.o")]
    libs = [FW_BUILD / "libsdfat.a", FW_BUILD / "libarduino.a"]
    r = subprocess.run(
        ["make", "--no-print-directory", "-C", str(rt.ROOT)] + [str(p) for p in objs + libs],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = tmp_path_factory.mktemp("sdcheck")
    flags = [
        "-mmcu=atmega328p",
        "-DF_CPU=16000000L",
        "-DARDUINO=10807",
        "-DARDUINO_AVR_UNO",
        "-DARDUINO_ARCH_AVR",
        "-Os",
        "-std=gnu++11",
        "-fno-exceptions",
        "-fno-threadsafe-statics",
        "-fno-rtti",
        "-ffunction-sections",
        "-fdata-sections",
        "-DSD_BACKEND_SDFAT=1",
        f"-I{rt.ROOT / 'firmware' / 'src'}",
        f"-I{rt.ROOT / 'firmware' / 'lib' / 'strapdown'}",
        f"-I{ARDUINO / 'cores' / 'arduino'}",
        f"-I{ARDUINO / 'variants' / 'standard'}",
    ]
    subprocess.run(["avr-g++", *flags, "-c", str(SD_CHECK_SRC), "-o", str(out / "check.o")], check=True)
    elf = out / "sd_backend_check.elf"
    subprocess.run(
        [
            "avr-g++",
            "-mmcu=atmega328p",
            "-Os",
            "-mrelax",
            "-Wl,--gc-sections",
            "-o",
            str(elf),
            str(out / "check.o"),
            *map(str, objs + libs),
        ],
        check=True,
    )
    return elf


def fat_image(path, mib=2100, spc=64, fat=32):
    """Sparse image; 2100 MiB with 32 KiB clusters like a real card (and >= 65525 clusters,
    which mtools needs to see FAT32)."""
    img = rt.make_image(path, mib << 20)
    subprocess.run(["mkfs.vfat", "-F", str(fat), "-s", str(spc), str(img)], check=True, capture_output=True)
    return img


def check_run(tmp_path, rigin, elf, img, *args, name="o", seconds=4):
    run = rt.run_rig(
        tmp_path / name, rigin, "--sd-image", img, "--mag", "none", *args, firmware=elf, seconds=seconds
    )
    res = {}
    for ln in run.lines:
        p = ln.split()
        if p and p[0].startswith("SDB_"):
            res.setdefault(p[0], []).append([int(x, 16) for x in p[1:]])
    return run, res


def mcopy_out(img, name):
    r = subprocess.run(["mcopy", "-n", "-i", str(img), f"::/{name}", "-"], capture_output=True, env=MT_ENV)
    return r.stdout if r.returncode == 0 else None


def check_block(run_number, k):
    b = bytearray((j * 7 + k * 13 + run_number) & 0xFF for j in range(512))
    b[0:4] = k.to_bytes(4, "little")
    return bytes(b)


def test_sd_backend_logs_two_runs_fsck_clean(tmp_path, rigin, sd_check_elf):
    img = fat_image(tmp_path / "card.img")
    other = os.urandom(70000)
    (tmp_path / "other.bin").write_bytes(other)
    subprocess.run(
        ["mcopy", "-i", str(img), str(tmp_path / "other.bin"), "::/Some long name.dat"],
        check=True,
        env=MT_ENV,
    )
    subprocess.run(
        ["mcopy", "-i", str(img), str(tmp_path / "other.bin"), "::/LOG00041.BIN"], check=True, env=MT_ENV
    )
    run, res = check_run(tmp_path, rigin, sd_check_elf, img)
    assert "SDB_DONE" in run.serial.decode("latin-1"), run.lines
    assert res["SDB_BEGIN"] == [[0, 0, 0]]
    assert [o[:2] for o in res["SDB_OPEN"]] == [[1, 42], [1, 43]]  # highest + 1
    assert res["SDB_WRITTEN"][0][:2] == [300, 8] and res["SDB_WRITTEN"][1][:2] == [5, 8]
    assert res["SDB_CLOSE"] == [[0, 0, 0], [0, 0, 0]]
    ok, out = fsck_clean(img)
    assert ok, out
    assert mcopy_out(img, "LOG00042.BIN") == b"".join(check_block(42, k) for k in range(300))
    assert mcopy_out(img, "LOG00043.BIN") == b"".join(check_block(43, k) for k in range(5))
    assert mcopy_out(img, "Some long name.dat") == other
    assert mcopy_out(img, "LOG00041.BIN") == other


# Timeline of one check run on the 2100 MiB card (SDB_TIME_US): run 1 open_next 0..0.6 s
# (FAT scan + chain writes), streaming 0.6..0.96 s, close 0.96..1.3 s; run 2 from 1.3 s.
def test_sd_backend_stall_and_write_error(tmp_path, rigin, sd_check_elf):
    img = fat_image(tmp_path / "stall.img")
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, "--fault", "sd-stall@0.7+250", name="s")
    t_open, t_stream, t_end = res["SDB_TIME_US"][0]
    assert t_stream < 0.7e6 < t_end  # the stall hit the streaming phase
    assert run.report["sd"]["stalls_applied"] == 1
    assert res["SDB_WRITTEN"][0][:2] == [300, 8]
    assert mcopy_out(img, "LOG00001.BIN") == b"".join(check_block(1, k) for k in range(300))
    # a data block answered "write error": logging stops with ST_SD_ERROR, the file keeps
    # the blocks before it and is closed cleanly
    img = fat_image(tmp_path / "werr.img")
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, "--fault", "sd-write-error@0.7", name="w")
    n, st = res["SDB_WRITTEN"][0][:2]
    assert 0 < n < 300 and st & 2 and not st & 8
    ok, out = fsck_clean(img)
    assert ok, out
    got = mcopy_out(img, "LOG00001.BIN")
    assert got is not None and len(got) == 512 * n, (None if got is None else len(got), n, res)
    bad = [k for k in range(n) if got[512 * k : 512 * k + 512] != check_block(1, k)]
    assert not bad, f"{len(bad)} of {n} blocks differ, first {bad[:5]}"


FSCK_POWER_CUT_OK = (
    "fsck.fat ",
    " files, ",
    "Free cluster summary",
    "Auto-correcting",
    "Leaving filesystem",
    "/LOG0000",
    "Truncating",
    "cluster chain length",
    "unused clusters",
    "Reclaimed",
    "FATs differ",
    "Using first FAT",
)


@pytest.mark.parametrize("cut_s", [0.3, 0.75, 1.1, 1.6])  # create, streaming, close, next create
def test_sd_backend_power_cut_leaves_a_readable_file(tmp_path, rigin, sd_check_elf, cut_s):
    img = fat_image(tmp_path / "cut.img")
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, "--fault", f"power-cut@{cut_s}")
    assert run.report["end_reason"] == "power_cut"
    ok, out = fsck_clean(img)
    if not ok:  # a cut inside the FAT work: lost clusters, size/chain, free count only
        bad = [ln for ln in out.splitlines() if ln and not any(a in ln for a in FSCK_POWER_CUT_OK)]
        assert not bad, out
    data = mcopy_out(img, "LOG00001.BIN")
    if cut_s < 0.6:
        assert data is None, "cut inside the first create: no directory entry yet"
        return
    good = 0  # the logged blocks form a prefix; nothing else is in the file
    while good * 512 + 512 <= len(data) and data[good * 512 : good * 512 + 512] == check_block(1, good):
        good += 1
    if len(data) == 256 << 20:  # not closed: the full preallocation
        assert 0 < good <= 300
    else:  # closed
        assert len(data) == 300 * 512 and good == 300
    if cut_s > 1.3:
        assert len(data) == 300 * 512


def test_sd_backend_reports_not_fat32_and_absent_card(tmp_path, rigin, sd_check_elf):
    # begin mounts and judges the volume (card kind 3 = FAT16); open_next refuses with the line
    img = fat_image(tmp_path / "f16.img", mib=64, spc=8, fat=16)
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, name="f16")
    assert "# card: FAT16, format FAT32 32K clusters" in run.serial.decode("latin-1")
    assert res["SDB_BEGIN"] == [[2, 3, 0]]  # ST_SD_ERROR, CARD_FAT16
    ok, n, st = res["SDB_OPEN"][0]
    assert ok == 0 and st & 0xFF == 0x02 and (st >> 8) == 0x100 - 12  # ERROR, SD_FAT32_E_FAT16
    assert run.report["sd"]["blocks_written"] == 0
    img = rt.make_image(tmp_path / "erased.img", 8 << 20)  # no file system at all
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, name="erased")
    assert "# card: error 03, format FAT32 32K clusters" in run.serial.decode("latin-1")
    run, res = check_run(tmp_path, rigin, sd_check_elf, img, "--fault", "sd-absent", name="absent")
    assert res["SDB_BEGIN"] == [[1, 1, 0]] and res["SDB_OPEN"][0][:2] == [0, 0]  # ABSENT, CARD_NONE
    assert "# card: none, insert one" in run.serial.decode("latin-1")

"""The board's USB port as a user meets it: the rig's live port (`strapdown-rig --pty`)
resets the virtual UNO whenever it is opened (DTR auto-reset) and runs the bootloader's
1.375 s before the firmware (rig/port.c), so the host's connection has to wait for the boot
banner; settings survive a reset and a power cycle only through `save` (EEPROM); and
`capture --start` gets the run from its header and sample 0.

Runs in real time (the rig paces itself to the wall clock): each test takes a few seconds.
No figure here is a wall-clock time: the boot delay is the rig's, counted in cycles."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_firmware_helpers import FW_ELF, FW_SD_ELF, RIG_BIN, SDFAT_DIR, need_rig

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "rig"))
import rigtools  # noqa: E402


class LiveRig:
    """strapdown-rig with its port at `link`, until stop() (SIGTERM: EEPROM, card image and
    report are written as at the end of a timed run)."""

    def __init__(self, tmp_path, name, firmware=FW_ELF, *args):
        need_rig()
        self.out = tmp_path / name
        self.link = str(tmp_path / f"{name}.port")
        rigin = rigtools.constant_rigin(
            tmp_path / f"{name}.rigin", seconds=1.0, gyro=(0, 0, 0), accel=(0, 0, 1.0)
        )
        cmd = [
            str(RIG_BIN),
            "--firmware",
            str(firmware),
            "--input",
            str(rigin),
            "--out",
            str(self.out),
            "--pty",
            self.link,
            "--seconds",
            "300",
            "--no-pins-bin",
            *[str(a) for a in args],
        ]
        self.proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 10
        while not os.path.exists(self.link):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"rig did not create its port: {self.proc.stderr.read()}")
            time.sleep(0.02)

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=30)
        assert self.proc.returncode == 0, self.proc.stderr.read()
        return json.loads((self.out / "rig-report.json").read_text())


@pytest.fixture()
def live(tmp_path):
    rigs = []

    def make(name, firmware=FW_ELF, *args):
        r = LiveRig(tmp_path, name, firmware, *args)
        rigs.append(r)
        return r

    yield make
    for r in rigs:
        if r.proc.poll() is None:
            r.proc.kill()
            r.proc.wait()


def _strapdown(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "strapdown.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_opening_the_port_resets_the_board_and_the_bootloader_eats_early_bytes(live):
    import serial

    rig = live("reset")
    for _ in range(2):
        with serial.Serial(rig.link, 500000, timeout=0.1) as s:
            s.write(b"status\n")  # at once, as the old host did: into the bootloader
            buf = b""
            deadline = time.monotonic() + 10
            while b"# sensors" not in buf and time.monotonic() < deadline:
                buf += s.read(4096)
            time.sleep(0.3)
            buf += s.read(4096)
        assert b"# strapdown " in buf and b"reset_cause 2" in buf  # external reset (EXTRF)
        assert b"ok status" not in buf  # never reached the firmware
    rep = rig.stop()
    assert rep["port"]["opens"] == 2 and rep["port"]["resets"] == 2 and rep["resets"] == 2
    assert rep["port"]["rx_dropped_in_bootloader"] == 2 * len(b"status\n")
    assert rep["port"]["boot_ms"] == pytest.approx(1375.0)
    assert rep["crashed"] is False


def test_no_reset_board_keeps_running_across_opens(live):
    import serial

    rig = live("noreset", FW_ELF, "--pty-no-reset")
    time.sleep(0.5)
    with serial.Serial(rig.link, 500000, timeout=0.1):
        pass
    r = _strapdown("device", "--port", rig.link, "--no-reset", "status")
    assert r.returncode == 0 and "ok status" in r.stdout, r.stderr
    rep = rig.stop()
    assert rep["port"]["resets"] == 0 and rep["resets"] == 0 and rep["port"]["opens"] == 2


def test_device_save_survives_the_reset_and_a_power_cycle(live, tmp_path):
    eeprom = tmp_path / "eeprom.bin"
    rig = live("save", FW_ELF, "--eeprom", eeprom)
    r = _strapdown(
        "device",
        "--port",
        rig.link,
        "set",
        "gyro_range_dps",
        "2000",
        "set",
        "declination_deg",
        "-19.5",
        "save",
    )
    assert r.returncode == 0, r.stderr
    assert "ok save" in r.stdout and "# strapdown " in r.stderr
    # a second call resets the board again: the values come back from EEPROM
    r = _strapdown("device", "--port", rig.link, "get", "gyro_range_dps", "get", "declination_deg")
    assert r.returncode == 0, r.stderr
    assert "ok gyro_range_dps 2000" in r.stdout and "ok declination_deg -19.5" in r.stdout
    rep = rig.stop()
    assert rep["port"]["resets"] == 2
    # power cycle: a new rig run from the saved EEPROM, asked over its scripted UART
    uart = tmp_path / "get.txt"
    uart.write_text("@0.5 get gyro_range_dps\nget declination_deg\n")
    rigin = rigtools.constant_rigin(tmp_path / "pc.rigin", seconds=1.0)
    run = rigtools.run_rig(
        tmp_path / "powercycle",
        rigin,
        "--eeprom",
        eeprom,
        "--uart-in",
        uart,
        "--no-pins-bin",
        firmware=FW_ELF,
        seconds=1.5,
    )
    text = run.serial.decode("latin-1")
    assert "warning eeprom" not in text
    assert "ok gyro_range_dps 2000" in text and "ok declination_deg -19.5" in text


def test_set_without_save_is_lost_at_the_next_open(live):
    rig = live("nosave")
    assert _strapdown("device", "--port", rig.link, "set", "gyro_range_dps", "1000").returncode == 0
    r = _strapdown("device", "--port", rig.link, "get", "gyro_range_dps")
    assert r.returncode == 0 and "ok gyro_range_dps 250" in r.stdout, r.stdout + r.stderr
    rig.stop()


def test_capture_start_records_the_run_from_sample_0(live, tmp_path):
    import strapdown

    rig = live("capture")
    out = tmp_path / "run.bin"
    r = _strapdown("capture", "--port", rig.link, "-o", str(out), "--start", "--blocks", "30")
    assert r.returncode == 0, r.stderr
    rig.stop()
    log = strapdown.read_log(str(out))
    assert log.header is not None
    assert log.integrity.bad_blocks == [] and log.integrity.sequence_gaps == []
    assert log.sample_index[0] == 0 and log.integrity.lost_samples == 0
    assert " 0 lost blocks, 0 missing at the start" in r.stdout, r.stdout


def test_capture_start_ends_when_the_board_ends_the_run(live, tmp_path):
    # the stop button pressed during the run (rig time 6 s: after the reset on open, the
    # 1.375 s bootloader and the commands): the capture ends with the run and says why,
    # instead of waiting for the 1000 blocks that never come
    import strapdown

    rig = live("stopbutton", FW_ELF, "--fault", "button@6+200")
    out = tmp_path / "run.bin"
    r = _strapdown("capture", "--port", rig.link, "-o", str(out), "--start", "--blocks", "1000")
    assert r.returncode == 0, r.stderr
    assert "the board ended the run ('# stop button'" in r.stderr, r.stderr
    rig.stop()
    log = strapdown.read_log(str(out))
    assert log.sample_index[0] == 0 and log.integrity.lost_samples == 0
    assert 0 < len(log.blocks) < 1000


def test_capture_start_on_an_sd_backend_board_says_why_and_how(live, tmp_path):
    if not SDFAT_DIR.is_dir() or not FW_SD_ELF.is_file():
        pytest.skip("needs the SD image (SdFat copy and `make firmware-sd`)")
    from strapdown.sim.runner import make_sd_image

    rig = live("sdbackend", FW_SD_ELF, "--sd-image", make_sd_image(tmp_path / "card.img"))
    r = _strapdown("capture", "--port", rig.link, "-o", os.devnull, "--start", "--seconds", "3")
    assert r.returncode != 0
    assert "backend sd" in r.stderr and "set backend both save" in r.stderr
    rig.stop()


def _sd_files(img, tmp_path):
    import strapdown

    out = subprocess.run(["mdir", "-b", "-i", str(img), "::"], capture_output=True, text=True).stdout
    names = sorted(ln.strip().lstrip(":/") for ln in out.splitlines() if ln.strip().upper().endswith(".BIN"))
    logs = {}
    for n in names:
        dst = tmp_path / n
        subprocess.run(["mcopy", "-o", "-i", str(img), f"::{n}", str(dst)], check=True, capture_output=True)
        logs[n] = strapdown.read_log(str(dst))
    return logs


def test_start_wait_stop_over_usb_is_a_clean_run_and_a_later_call_resets_first(live, tmp_path):
    import shutil

    if not SDFAT_DIR.is_dir() or not FW_SD_ELF.is_file():
        pytest.skip("needs the SD image (SdFat copy and `make firmware-sd`)")
    if not shutil.which("mdir") or not shutil.which("fsck.fat"):
        pytest.skip("needs mtools and dosfstools")
    from test_firmware_helpers import fsck_clean

    from strapdown.sim.runner import make_sd_image

    img = make_sd_image(tmp_path / "card.img")
    rig = live("cleanstop", FW_SD_ELF, "--sd-image", img)
    # autostart off (saved), so that no run begins between the calls whatever their timing
    r = _strapdown(
        "device", "--port", rig.link, "set", "autostart_s", "0", "save", "start", "wait", "2", "stop"
    )
    assert r.returncode == 0 and "ok start" in r.stdout and "ok stop" in r.stdout, r.stdout + r.stderr
    # a run started in one call and stopped in another: the second open resets the board first
    assert _strapdown("device", "--port", rig.link, "start").returncode == 0
    time.sleep(2)
    assert _strapdown("device", "--port", rig.link, "stop").returncode == 0
    rig.stop()
    ok, out = fsck_clean(img)
    assert ok, out
    logs = _sd_files(img, tmp_path)
    assert sorted(logs) == ["LOG00001.BIN", "LOG00002.BIN"]
    clean, cut = logs["LOG00001.BIN"].integrity, logs["LOG00002.BIN"].integrity
    assert clean.stopped_cleanly and clean.trailing_erased_blocks == 0 and clean.lost_samples == 0
    assert not cut.stopped_cleanly and cut.trailing_erased_blocks > 0  # ended by the reset, like a power cut

"""Ending a run in the field and the boot handshake a host relies on (docs/firmware.md
"Stop button", "max_duration_s"; docs/commands.md "Boot and autostart"): the stop button on
D9 (the rig presses it with --fault button@T+MS), `max_duration_s`, the LED confirming the
stop, the boot banner, a command cancelling the autostart, `stop` during an autostarted run,
and `save` keeping every parameter over a power cycle. The serial image runs everywhere;
the SD cases (file truncated, fsck-clean) need the SdFat copy and skip otherwise."""

import re
import shutil
import sys
from pathlib import Path

import pytest
from test_firmware_helpers import FW_SD_ELF, SDFAT_DIR, fsck_clean, read, run, text_lines

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))
import rigtools as rt  # noqa: E402

RATE_HZ = 250
F_CPU = 16e6
LED = 7
# board.h / console.cpp: the button must read pressed for 13 ticks of 4.1 ms (53 ms)
DEBOUNCE_S = 13 * 4096e-6
# main.cpp: 2 s of flicker (131 ms on, 131 ms off) after a run stopped
FLICKER_S = 31 * 65536e-6


def _uart(tmp_path, name, lines):
    p = tmp_path / f"{name}-uart.txt"
    p.write_text("".join(f"@{t:g} {cmd}\n" for t, cmd in lines))
    return str(p)


def _led_rises(res, t0, t1):
    pins = rt.read_pins(Path(res.out_dir) / "pins.bin")
    return [c / F_CPU for c in rt.edges(pins, LED, 1) if t0 <= c / F_CPU < t1]


def _led_level_end(res):
    return res.rig_report["stages"]["led"]["level_end"]


def test_button_press_ends_the_run_with_an_end_block_and_the_led_confirms(tmp_path):
    # bounces (20 ms presses) do nothing; a 150 ms press at 2.0 s stops the run
    res = run(
        tmp_path,
        "button",
        "static",
        seconds=5.0,
        uart_in=_uart(tmp_path, "b", [(0.05, "start")]),
        faults=["button@1.0+20", "button@1.05+20", "button@1.1+30", "button@2.0+150"],
    )
    lines = text_lines(res)
    assert "# stop button" in lines and lines.count("# stop button") == 1, lines
    assert [f["applied"] for f in res.rig_report["faults"]] == [1, 1, 1, 1]
    log = read(res)
    integ = log.integrity
    assert integ.stopped_cleanly and integ.bad_blocks == [] and integ.lost_samples == 0
    t0 = log.header.start_mcu_time_us / 1e6
    t_stop = t0 + len(log.sample_index) / RATE_HZ  # the last sample logged
    assert 2.0 + DEBOUNCE_S - 0.02 <= t_stop <= 2.0 + DEBOUNCE_S + 0.1, t_stop
    # LED: one flash per 1.05 s while logging, then 2 s of flicker (one rise per 262 ms),
    # then steady on
    assert len(_led_rises(res, 0.3, 2.0)) <= 2
    flicker = _led_rises(res, t_stop, t_stop + FLICKER_S + 0.1)
    assert len(flicker) >= 6, flicker
    assert _led_rises(res, t_stop + FLICKER_S + 0.3, 5.0) == [] and _led_level_end(res) == 1


def test_a_short_bounce_alone_never_stops(tmp_path):
    res = run(
        tmp_path,
        "bounce",
        "static",
        seconds=2.5,
        uart_in=_uart(tmp_path, "b", [(0.05, "start")]),
        faults=[f"button@{1.0 + 0.06 * k:.2f}+30" for k in range(8)],
    )
    assert not any(l.startswith("# stop") for l in text_lines(res))
    assert not read(res).integrity.stopped_cleanly  # still logging at the end


def test_max_duration_s_ends_the_run_after_that_many_seconds_of_samples(tmp_path):
    res = run(
        tmp_path,
        "maxdur",
        "static",
        seconds=4.0,
        uart_in=_uart(tmp_path, "m", [(0.05, "set max_duration_s 2"), (0.1, "start")]),
    )
    lines = text_lines(res)
    assert "ok max_duration_s 2" in lines and "# stop max_duration_s" in lines, lines
    log = read(res)
    integ = log.integrity
    assert integ.stopped_cleanly and integ.lost_samples == 0 and integ.sample_gaps == []
    n = len(log.sample_index)
    # stops at the first loop pass after sample index 500 (a batch of 3, the FIFO drain)
    assert 2 * RATE_HZ <= n <= 2 * RATE_HZ + 12, n


def test_boot_banner_is_the_first_line_and_a_command_cancels_the_autostart(tmp_path):
    res = run(tmp_path, "cancel", "static", seconds=7.0, uart_in=_uart(tmp_path, "c", [(0.5, "get rate_hz")]))
    data = Path(res.serial_path).read_bytes()
    first = data.split(b"\n")[0].decode()
    assert re.fullmatch(r"# strapdown \S+ reset_cause \d+", first), first
    lines = text_lines(res)
    i = lines.index("# autostart cancelled")
    assert lines[i + 1] == "ok rate_hz 250"  # the reply after the notice
    assert "# autostart" not in lines and res.log_path is None  # no run began


def test_stop_works_during_an_autostarted_run(tmp_path):
    res = run(tmp_path, "autostop", "static", seconds=7.5, uart_in=_uart(tmp_path, "s", [(6.5, "stop")]))
    lines = text_lines(res)
    assert "# autostart" in lines and "ok stop" in lines
    assert lines.index("ok stop") > lines.index("# autostart")
    log = read(res)
    assert log.integrity.stopped_cleanly
    assert 5.0 <= log.header.start_mcu_time_us / 1e6 < 5.5


SAVED = [
    ("gyro_range_dps", "2000"),
    ("declination_deg", "-19.5"),
    ("max_duration_s", "3600"),
    ("autostart_s", "0"),
    ("backend", "both"),
    ("taps", "4"),
    ("kf_q", "0.1"),
    ("gyro_bias_x", "-37"),
    ("mag_si_xy", "0.0125"),
    ("dlpf", "3"),
    ("sd_cs_pin", "9"),
]


def test_save_keeps_every_parameter_over_a_power_cycle(tmp_path):
    ee = tmp_path / "eeprom.bin"
    ee.write_bytes(b"\xff" * 1024)
    cmds = [(0.5 + 0.05 * k, f"set {n} {v}") for k, (n, v) in enumerate(SAVED)] + [(1.5, "save")]
    res = run(tmp_path, "save", "static", seconds=2.0, uart_in=_uart(tmp_path, "s", cmds), eeprom=str(ee))
    lines = text_lines(res)
    # the value each `set` stored, as the firmware shows it (declination in 0.0055 deg steps)
    shown = {n: [l.split()[2] for l in lines if l.startswith(f"ok {n} ")] for n, _ in SAVED}
    assert all(len(v) == 1 for v in shown.values()), lines
    assert float(shown["declination_deg"][0]) == pytest.approx(-19.5, abs=0.003)
    assert "ok save" in lines
    again = tmp_path / "again.bin"  # the rig saved the EEPROM into `ee` at the end
    shutil.copyfile(ee, again)
    res2 = run(
        tmp_path,
        "boot2",
        "static",
        seconds=1.5,
        uart_in=_uart(tmp_path, "g", [(0.5, "get")]),
        eeprom=str(again),
    )
    got = text_lines(res2)
    assert not any("warning eeprom" in l for l in got), got
    for n, _ in SAVED:
        assert f"# {n} {shown[n][0]}" in got, (n, shown[n], [l for l in got if l.startswith(f"# {n} ")])


# ---- the SD image: the file is truncated at the stop and fsck-clean ----
def _need_sd():
    if not SDFAT_DIR.is_dir():
        pytest.skip(f"SdFat not installed ({SDFAT_DIR} absent; see docs/firmware.md 'SD backend')")
    if not FW_SD_ELF.is_file():
        pytest.skip(f"{FW_SD_ELF} missing: run `make firmware-sd`")
    for tool in ("mkfs.vfat", "fsck.fat", "mcopy", "mdir"):
        if not shutil.which(tool):
            pytest.skip(f"needs {tool} (dosfstools, mtools)")


def _sd_stop_run(tmp_path, name, lines, faults=()):
    _need_sd()
    from strapdown.sim.runner import make_sd_image

    img = make_sd_image(tmp_path / f"{name}.img")
    res = run(
        tmp_path,
        name,
        "static",
        seconds=5.0,
        firmware=FW_SD_ELF,
        sd_image=str(img),
        uart_in=_uart(tmp_path, name, lines),
        faults=list(faults),
    )
    return res, img


@pytest.mark.parametrize("how", ["button", "max_duration_s"])
def test_sd_run_ended_in_the_field_is_truncated_and_fsck_clean(tmp_path, how):
    if how == "button":
        res, img = _sd_stop_run(tmp_path, how, [(0.05, "start")], ["button@2.5+200"])
    else:
        res, img = _sd_stop_run(tmp_path, how, [(0.05, "set max_duration_s 2"), (0.1, "start")])
    assert f"# stop {how}" in text_lines(res)
    ok, out = fsck_clean(img)
    assert ok, out
    log = read(res)  # LOG00001.BIN off the card
    integ = log.integrity
    assert log.header.storage_backend == "sd"
    assert integ.stopped_cleanly and integ.bad_blocks == [] and integ.lost_samples == 0
    # truncated to the blocks written: no erased tail of the 256 MiB preallocation
    assert integ.trailing_erased_blocks == 0 and not integ.torn_tail
    assert integ.file_size == 512 * integ.total_blocks < (1 << 20)  # header + data + END
    if how == "max_duration_s":
        assert 2 * RATE_HZ <= len(log.sample_index) <= 2 * RATE_HZ + 12
    # the LED flickers once the file is closed, then shows ready
    t_end = log.header.start_mcu_time_us / 1e6 + len(log.sample_index) / RATE_HZ
    assert len(_led_rises(res, t_end, t_end + FLICKER_S + 1.0)) >= 6
    assert _led_level_end(res) == 1

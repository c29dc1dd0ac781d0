"""Virtual rig: each simulated GY-87 part against its datasheet, through the probe
firmware (rig/probe/probe.c) running in strapdown-rig. Builds with `make rig`."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))
import rigtools as rt  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def built():
    rt.ensure_built()


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """One default probe run shared by the read-only checks below."""
    d = tmp_path_factory.mktemp("base")
    rigin = rt.constant_rigin(d / "s.rigin")
    (d / "rx.txt").write_text("@0.05 hello rig\n")
    img = rt.make_image(d / "sd.img")
    run = rt.run_rig(d / "out", rigin, "--sd-image", img, "--uart-in", d / "rx.txt")
    return run


def test_probe_completes(base):
    p = base.probe()
    assert "PROBE_START" in p and "PROBE_DONE" in p
    assert base.report["end_reason"] == "stopped_sleep_cli"
    assert base.report["crashed"] is False


def test_mpu_whoami_and_register_writes(base):
    p = base.probe()
    assert p["MPU_WHOAMI"] == ["68"]
    # SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, PWR_MGMT_1 read back as written
    assert p["MPU_REGS"] == ["03", "03", "08", "10", "01"]
    assert p["MPU_INT"] == ["0"]


def test_mpu_data_quantized_with_selected_ranges(base):
    ax, ay, az, t, gx, gy, gz = map(int, base.probe()["MPU_DATA"])
    # +-8 g: 4096 LSB/g; +-500 dps: 65.5 LSB/(deg/s); temp = raw/340 + 36.53
    assert (ax, ay, az) == (round(0.1 * 4096), round(-0.2 * 4096), 4096)
    assert (gx, gy, gz) == (655, -1310, 1965)
    assert abs(t / 340 + 36.53 - 15.0) < 0.5 / 340


def test_mpu_saturates_at_int16(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", gyro=(600.0, -900.0, 0.0), accel=(9.0, -20.0, 1.0))
    p = rt.run_rig(tmp_path / "o", rigin, "--sd", "none").probe()
    ax, ay, az, t, gx, gy, gz = map(int, p["MPU_DATA"])
    assert (ax, ay) == (32767, -32768) and (gx, gy) == (32767, -32768)


@pytest.mark.parametrize("who", ["0x70", "0x72", "0x98"])
def test_mpu_clone_whoami(tmp_path, who):
    rigin = rt.constant_rigin(tmp_path / "s.rigin")
    p = rt.run_rig(tmp_path / "o", rigin, "--mpu-whoami", who, "--sd", "none").probe()
    assert p["MPU_WHOAMI"] == [who[2:]]
    assert p["HMC_ID"] == ["H43"]


def test_mpu_absent_nacks_and_hides_magnetometer(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.2)
    run = rt.run_rig(tmp_path / "o", rigin, "--mpu-whoami", "none", "--sd", "none")
    p = run.probe()
    assert p["MPU_WHOAMI"] == ["ERR", str(0x20)]  # SLA+W NACK
    assert "MAG_NONE" in p
    assert run.report["i2c"]["devices"]["mpu"]["nacks"] >= 1


@pytest.mark.parametrize("ppm", [0.0, 500.0, -300.0])
def test_data_ready_period_follows_smplrt_div_and_ppm(tmp_path, ppm):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.5)
    run = rt.run_rig(tmp_path / "o", rigin, "--mpu-ppm", ppm, "--sd", "none", "--mag", "none")
    pins = run.pins()
    ((w0, w1),) = rt.high_windows(pins, 4)  # D4: probe runs SMPLRT_DIV = 9
    rises = [c for c in rt.edges(pins, 2) if w0 <= c <= w1]
    assert len(rises) >= 9
    period = (rises[-1] - rises[0]) / (len(rises) - 1)
    # 1 kHz gyro rate (DLPF on) / (1 + 9) = 100 Hz; the clock runs (1 + ppm) fast
    expect = rt.F_CPU / (100.0 * (1 + ppm * 1e-6))
    assert abs(period - expect) < 1.0
    # pulse mode: INT high for 50 us (register map, INT_PIN_CFG r55)
    falls = rt.edges(pins, 2, 0)
    widths = [f - r for r, f in zip(rt.edges(pins, 2), falls) if f > r]
    assert widths and all(abs(w - 800) <= 1 for w in widths[:5])


def test_latched_int_held_until_status_read(base):
    held, status, after = base.probe()["MPU_LATCH"]
    assert (held, status, after) == ("1", "01", "0")


def test_fifo_count_overflow_and_reset(base):
    p = base.probe()
    # 10 samples at 1 kHz, accel + gyro = 12 bytes each (register map, FIFO_EN r35)
    assert int(p["FIFO_COUNT"][0]) in (120, 132)
    # first FIFO record = accel xyz, gyro xyz of the same sample as the data registers
    assert list(map(int, p["FIFO_FIRST"])) == [410, -819, 4096, 655, -1310, 1965]
    status, count = p["FIFO_OVF"]
    assert int(status, 16) & 0x10 and int(count) == 1024
    assert p["FIFO_RESET"] == ["0"]
    assert base.report["mpu"]["fifo_overflows"] >= 1


def test_magnetometer_only_reachable_with_bypass(base):
    p = base.probe()
    assert p["MAG_PRE"] == ["32", "32"]  # 0x20: SLA+W NACK for HMC and QMC
    assert p["HMC_ID"] == ["H43"]
    assert p["MAG_POST"] == ["32"]


def test_hmc_data_order_gain_and_status(base):
    x, z, y, sr = base.probe()["HMC_DATA"]
    # X, Z, Y big-endian; gain 1090 LSB/G (CRB 0x20)
    assert (int(x), int(z), int(y)) == (218, 436, -109)
    assert int(sr, 16) & 1  # RDY
    x, z, y = map(int, base.probe()["HMC_DATA230"])
    assert (x, z, y) == (46, 92, -23)  # gain 230 LSB/G


def test_hmc_overflow_reads_minus_4096(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", mag=(2.0, -0.1, 0.4))
    run = rt.run_rig(tmp_path / "o", rigin, "--sd", "none")
    x, z, y, _ = run.probe()["HMC_DATA"]
    assert (int(x), int(z), int(y)) == (-4096, 436, -109)  # 2.0 G * 1090 > 2047
    x, z, y = map(int, run.probe()["HMC_DATA230"])
    assert (x, z, y) == (460, 92, -23)
    assert run.report["mag"]["overflow_readings"] >= 1


def test_qmc5883l_clone(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", mag=(0.2, -0.1, 0.4))
    run = rt.run_rig(tmp_path / "o", rigin, "--mag", "qmc", "--sd", "none")
    p = run.probe()
    assert "QMC_ID" in p and "HMC_ID" not in p
    x, y, z, st_before, st_after = p["QMC_DATA"]
    assert (int(x), int(y), int(z)) == (600, -300, 1200)  # 8 G range: 3000 LSB/G, X Y Z LE
    assert int(st_before, 16) & 1 and not int(st_after, 16) & 1  # DRDY cleared by data read


def test_bmp180_datasheet_worked_example():
    out = subprocess.run(
        [str(rt.RIG), "--bmp180-compensate", "27898,23843,0"], capture_output=True, text=True, check=True
    ).stdout
    r = json.loads(out)
    assert r["t_c10"] == 150 and r["p_pa"] == 69964
    assert (r["inverse_ut"], r["inverse_up"]) == (27898, 23843)


def test_bmp180_in_rig_matches_worked_example(base):
    p = base.probe()
    assert p["BMP_ID"] == ["55"]
    assert list(map(int, p["BMP_CAL"])) == [
        408,
        -72,
        -14383,
        32741,
        32757,
        23153,
        6190,
        4,
        -32768,
        -8711,
        2868,
    ]
    assert p["BMP_UT"][0] == "27898"
    oss0 = p["BMP_P"]
    lines = [ln.split()[1:] for ln in base.lines if ln.startswith("BMP_P ")]
    assert [ln[0] for ln in lines] == ["0", "1", "2", "3"]
    assert lines[0][1] == "23843"
    for _oss, _up, _wait, t, pa in lines:
        assert (int(t), int(pa)) == (150, 69964)
    assert oss0  # noqa


def test_bmp180_conversion_times_scale_with_oss(base):
    ut_wait = int(base.probe()["BMP_UT"][1])
    waits = [int(ln.split()[3]) for ln in base.lines if ln.startswith("BMP_P ")]
    # datasheet table: 4.5 ms (temperature, oss 0), 7.5, 13.5, 25.5 ms
    for w, ms in zip(waits, (4.5, 7.5, 13.5, 25.5)):
        assert abs(w / ut_wait - ms / 4.5) < 0.12 * ms / 4.5


def test_bmp180_inverts_other_conditions(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", temp_c=27.34, pressure_pa=101325.0)
    lines = [
        ln.split()[1:]
        for ln in rt.run_rig(tmp_path / "o", rigin, "--sd", "none").lines
        if ln.startswith("BMP_P ")
    ]
    for _oss, _up, _wait, t, pa in lines:
        assert int(t) == 273
        assert abs(int(pa) - 101325) <= 2


def test_markers_led_stack_and_uart(base):
    st = base.report["stages"]
    assert st["acquire"]["pulses"] == 3
    assert abs(st["acquire"]["mean_pulse_cycles"] - 1600) < 20  # _delay_us(100)
    assert base.report["led_transitions"] == 4
    assert st["busy"]["pulses"] == 1 and 0.9 < base.report["cpu_load"] <= 1.0
    assert 0 < base.report["stack_free_min_bytes"] < 2048
    assert base.report["stack_paint_found"] is True
    assert base.probe()["RX_LINE"] == ["hello", "rig"]
    assert base.report["uart"]["tx_bytes"] == len(base.serial)
    assert base.serial.startswith(b"PROBE_START\n")


def test_pins_file_format(base):
    pins = base.pins()
    assert {p for c, p, l in pins if c == 0} == {2, 3, 4, 5, 6, 7, 10}
    cycles = [c for c, p, l in pins]
    assert cycles == sorted(cycles) and cycles[-1] <= base.report["cycles"]


def test_eeprom_persists_between_runs(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.1)
    ee = tmp_path / "ee.bin"
    a = rt.run_rig(tmp_path / "a", rigin, "--eeprom", ee, "--sd", "none").probe()
    b = rt.run_rig(tmp_path / "b", rigin, "--eeprom", ee, "--sd", "none").probe()
    assert a["EEPROM0"] == ["ff"] and b["EEPROM0"] == ["00"]
    assert ee.stat().st_size == 1024


def test_uart_raw_input(tmp_path):
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.1)
    (tmp_path / "in.bin").write_bytes(b"raw\x01bytes\n")
    p = rt.run_rig(
        tmp_path / "o", rigin, "--uart-in", tmp_path / "in.bin", "--sd", "none", "--mpu-whoami", "none"
    ).probe()
    assert p["RX_LINE"] == ["raw\x01bytes"]


def test_bad_inputs_are_rejected_clearly(tmp_path):
    good = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.01)
    bad = tmp_path / "bad.rigin"
    bad.write_bytes(b"NOTRIGIN" + bytes(56))
    nan = rt.write_rigin(tmp_path / "nan.rigin", [(0,) * 10 + (math.nan,)] * 3)
    short = tmp_path / "short.rigin"
    short.write_bytes(good.read_bytes()[:100])
    cases = [
        (["--input", bad], "magic"),
        (["--input", nan], "not finite"),
        (["--input", short], "shorter"),
        (["--input", good, "--fault", "nack:gps"], "bad --fault"),
        (["--input", good, "--mag", "ak8963"], "--mag"),
        (["--input", good, "--sd-image", tmp_path / "missing.img"], "cannot open"),
    ]
    for args, msg in cases:
        cmd = [str(rt.RIG), "--firmware", str(rt.PROBE), "--out", str(tmp_path / "o")] + [
            str(a) for a in args
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and msg in r.stderr, (args, r.stderr)
    r = subprocess.run(
        [
            str(rt.RIG),
            "--firmware",
            str(tmp_path / "nofw.elf"),
            "--input",
            str(good),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "firmware" in r.stderr


def test_watchdog_reset_keeps_the_sensors_running(tmp_path):
    """An MCU reset (watchdog) does not reset the GY-87: the MPU keeps its config and
    sample clock, and the rig keeps simulating it (rig/probe/wdt/probe_wdt.c)."""
    rigin = rt.constant_rigin(tmp_path / "s.rigin", seconds=0.3)
    run = rt.run_rig(tmp_path / "o", rigin, "--sd", "none", firmware=rt.BUILD / "probe_wdt.elf")
    assert run.lines[0] == "BOOT 0 power" and run.lines[2] == "BOOT 1 wdt"
    n0, n1 = int(run.lines[1].split()[1]), int(run.lines[3].split()[1])
    assert n0 >= 5 and abs(n1 - n0) <= 1  # 250 Hz INT before and after the reset
    assert run.lines[4] == "DONE"
    assert run.report["resets"] == 1


def test_i2c_runs_at_the_programmed_400khz(base):
    """TWBR = 12 -> SCL = 16 MHz / (16 + 2 * 12) = 400 kHz (ATmega328P 22.5.2): a burst read
    of 14 bytes is START, SLA+W, reg, rep. START, SLA+R, 14 data = 17 bytes of 9 SCL."""
    ((r, f),) = rt.high_windows(base.pins(), 5)
    bus_cycles = 17 * 9 * 40 + 2 * 40
    assert bus_cycles <= f - r <= bus_cycles * 1.25


def test_bmp180_inversion_round_trips_over_the_operating_range():
    """UT/UP from the rig's inversion, fed to the datasheet compensation, give back the
    scenario's temperature (0.1 degC bin) and pressure (+-1 Pa) for -20..60 degC,
    300..1100 hPa (DS "operating range") and every oss."""
    for t_c in (-20.0, 21.37, 59.9):
        for p_pa in (30000.0, 101325.0, 110000.0):
            for oss in range(4):
                out = subprocess.run(
                    [str(rt.RIG), "--bmp180-invert", f"{t_c},{p_pa},{oss}"],
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
                r = json.loads(out)
                assert r["t_c10"] == round(t_c * 10), (t_c, p_pa, oss, r)
                assert abs(r["p_pa"] - p_pa) <= 1, (t_c, p_pa, oss, r)

"""strapdown device against a fake responder on a pseudo-terminal: the boot banner a
reset board sends, the one-connection command sequence, 'stop' before commands that need an
idle board and the retry after 'err busy' (an autostart during the connection)."""

import os
import threading
import time
import tty

import pytest

from strapdown import cli
from strapdown.log import writer as logwriter
from strapdown.serial_link import Device, DeviceError

RESPONDERS = []


class Responder(threading.Thread):
    """Answers like the firmware: 'ok ...' / 'err ...'; interleaves a log block (logging to serial)."""

    def __init__(self, master, silent=False, banner=True, logging=False):
        super().__init__(daemon=True)
        self.master = master
        self.silent = silent
        self.banner = banner  # repeat a boot banner until the first line comes
        self.logging = logging  # an autostarted run: 'set'/'save' answer err busy
        self.lines = []
        self.stopped = False
        RESPONDERS.append(self)
        self.params = {"cf_alpha_q16": "62259", "gyro_range_dps": "250", "declination_deg": "0"}
        self.block = logwriter.make_log(logwriter.make_records(10))[512:1024]

    def run(self):
        buf = b""
        import select

        while True:
            if self.banner:  # like a board reset by each open
                r, _, _ = select.select([self.master], [], [], 0.5)
                if self.stopped:  # the fixture closed the pty (its fd may be reused)
                    return
                if not r:
                    os.write(
                        self.master, b"# strapdown test-fw reset_cause 2\n# sensors mpu 0x68 mag 1 baro 1\n"
                    )
                    continue
            if self.stopped:
                return
            try:
                d = os.read(self.master, 1024)
            except OSError:
                return
            if not d:
                return
            buf += d
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                line = line.decode()
                self.lines.append(line)
                if self.silent:
                    continue
                w = line.split()
                if self.logging and w[:1] in (["set"], ["save"]):
                    rep = b"err busy: stop logging first\n"
                elif w == ["stop"]:
                    self.logging = False
                    rep = b"ok stop\n"
                elif w == ["status"]:
                    rep = b"state idle\nrate 250\nok status\n"
                elif w[:1] == ["get"] and len(w) == 2 and w[1] in self.params:
                    rep = f"ok {w[1]} {self.params[w[1]]}\n".encode()
                elif w[:1] == ["set"] and len(w) == 3:
                    if (
                        w[1] in self.params
                        or w[1][:-2] in ("gyro_bias", "accel_offset", "mag_hard_iron")
                        or w[1] == "soft_iron"
                        or w[1].startswith("mag_si_")
                    ):
                        self.params[w[1]] = w[2]
                        rep = f"ok {w[1]} {w[2]}\n".encode()
                    else:
                        rep = f"err unknown parameter {w[1]}\n".encode()
                elif w == ["save"]:
                    rep = b"# writing EEPROM\nok save\n"
                elif w == ["start"]:
                    rep = self.block + b"ok started\n"
                else:
                    rep = b"err unknown command\n"
                os.write(self.master, rep)


@pytest.fixture()
def pty_dev():
    m, s = os.openpty()
    tty.setraw(s)
    yield m, os.ttyname(s)
    for r in RESPONDERS:
        r.stopped = True
    os.close(s)
    for r in RESPONDERS:
        r.join(2.0)
    RESPONDERS.clear()
    os.close(m)


def test_status_get_set_start(pty_dev, capsys):
    m, port = pty_dev
    r = Responder(m)
    r.start()
    assert cli.main(["device", "--port", port, "status"]) == 0
    out = capsys.readouterr().out
    assert "state idle" in out and "ok status" in out
    assert cli.main(["device", "--port", port, "set", "cf_alpha_q16", "64880"]) == 0
    assert cli.main(["device", "--port", port, "get", "cf_alpha_q16"]) == 0
    assert "cf_alpha_q16 64880" in capsys.readouterr().out
    assert cli.main(["device", "--port", port, "start"]) == 0  # a log block before the reply is skipped
    assert "ok started" in capsys.readouterr().out
    assert cli.main(["device", "--port", port, "set", "bogus", "1"]) == 1
    assert "unknown parameter" in capsys.readouterr().err
    assert cli.main(["device", "--port", port, "raw", "frobnicate", "now"]) == 1
    assert r.lines[-1] == "frobnicate now"


def test_one_session_sequence_waits_for_banner_and_stops_first(pty_dev, capsys):
    m, port = pty_dev
    r = Responder(m)
    r.start()
    assert (
        cli.main(
            [
                "device",
                "--port",
                port,
                "set",
                "gyro_range_dps",
                "2000",
                "set",
                "declination_deg",
                "-19.5",
                "save",
            ]
        )
        == 0
    )
    # nothing was written before the banner; stop first (the commands need an idle board)
    assert r.lines == ["stop", "set gyro_range_dps 2000", "set declination_deg -19.5", "save"]
    out = capsys.readouterr()
    assert "ok save" in out.out and "# strapdown test-fw" in out.err


def test_autostarted_run_is_stopped_and_the_command_retried(pty_dev):
    m, port = pty_dev
    r = Responder(m, banner=False)
    r.start()
    from strapdown.serial_link import open_session

    dev = open_session(port, reset=False, idle=False)
    r.logging = True  # the autostart fired after the connection began
    try:
        assert dev.check("set declination_deg -19.5")[-1] == "ok declination_deg -19.5"
    finally:
        dev.close()
    assert r.lines == ["set declination_deg -19.5", "stop", "set declination_deg -19.5"]


def test_status_only_does_not_stop_and_no_reset_skips_the_banner(pty_dev):
    m, port = pty_dev
    r = Responder(m, banner=False)
    r.start()
    t0 = time.monotonic()
    assert cli.main(["device", "--port", port, "--no-reset", "status"]) == 0
    assert r.lines == ["status"] and time.monotonic() - t0 < 2.0


def test_no_banner_says_what_to_check(pty_dev, capsys):
    m, port = pty_dev
    Responder(m, banner=False).start()
    assert cli.main(["device", "--port", port, "--boot-timeout", "0.5", "status"]) == 1
    err = capsys.readouterr().err
    assert "no boot banner" in err and "--no-reset" in err and "--baud" in err


def test_command_words_parse_into_lines():
    from strapdown.commands.device import needs_idle, parse_commands
    from strapdown.errors import UserError

    assert parse_commands(["set", "alpha", "0.9", "get", "alpha", "get", "save", "start"]) == [
        "set alpha 0.9",
        "get alpha",
        "get",
        "save",
        "start",
    ]
    assert parse_commands(["calibrate", "static", "raw", "set", "x", "1"]) == ["calibrate static", "set x 1"]
    assert parse_commands(["start", "wait", "2.5", "stop", "wait", "status"]) == [
        "start",
        "wait 2.5",
        "stop",
        "wait",
        "status",
    ]
    assert needs_idle(["status", "save"]) and not needs_idle(["status", "get", "calibrate stop", "start"])
    for bad in (["set", "alpha"], ["set", "alpha", "save"], ["calibrate", "sideways"], ["frob"], []):
        with pytest.raises(UserError):
            parse_commands(bad)


def test_calibration_values_sent_with_device_class(pty_dev):
    m, port = pty_dev
    r = Responder(m)
    r.start()
    from strapdown.serial_link import send_calibration as send

    sent = send(
        {"gyro_bias_lsb": [120, -45, 30], "mag_soft_iron_q14": [16384, 0, 0, 0, 16384, 0, 0, 0, 16384]}, port
    )
    assert r.lines[0] == "stop"  # one connection: banner, stop, sets, save
    assert sent[:3] == ["gyro_bias_x", "gyro_bias_y", "gyro_bias_z"] and sent[-1] == "soft_iron"
    assert "set gyro_bias_y -45" in r.lines and "set mag_si_xx 1.0000" in r.lines and r.lines[-1] == "save"


def test_timeout_and_usage_errors(pty_dev, capsys, tmp_path):
    m, port = pty_dev
    Responder(m, silent=True, banner=False).start()
    assert cli.main(["device", "--port", port, "--no-reset", "--timeout", "0.3", "status"]) == 1
    assert "no reply" in capsys.readouterr().err
    assert cli.main(["device", "--port", port, "set", "x"]) == 1
    assert "usage" in capsys.readouterr().err
    assert cli.main(["device", "--port", str(tmp_path / "nope"), "status"]) == 1
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(DeviceError):
        Device(str(f))


def test_start_wait_stop_is_one_session(pty_dev):
    m, port = pty_dev
    r = Responder(m)
    r.start()
    t0 = time.monotonic()
    assert cli.main(["device", "--port", port, "start", "wait", "0.5", "stop"]) == 0
    assert r.lines == ["start", "stop"] and time.monotonic() - t0 >= 0.5

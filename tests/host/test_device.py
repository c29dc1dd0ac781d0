"""strapdown device against a fake responder on a pseudo-terminal."""
import os
import threading
import tty

import pytest

from strapdown import cli
from strapdown.log import writer as logwriter
from strapdown.commands.device import Device, DeviceError


class Responder(threading.Thread):
    """Answers like the firmware: 'ok ...' / 'err ...'; interleaves a log block (logging to serial)."""

    def __init__(self, master, silent=False):
        super().__init__(daemon=True)
        self.master = master
        self.silent = silent
        self.lines = []
        self.params = {"cf_alpha_q16": "62259"}
        self.block = logwriter.make_log(logwriter.make_records(10))[512:1024]

    def run(self):
        buf = b""
        while True:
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
                if w == ["status"]:
                    rep = b"state idle\nrate 250\nok status\n"
                elif w[:1] == ["get"] and len(w) == 2 and w[1] in self.params:
                    rep = f"ok {w[1]} {self.params[w[1]]}\n".encode()
                elif w[:1] == ["set"] and len(w) == 3:
                    if w[1] in self.params or w[1][:-2] in ("gyro_bias", "accel_offset", "mag_hard_iron") \
                            or w[1] == "soft_iron" or w[1].startswith("mag_si_"):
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
    os.close(m)
    os.close(s)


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
    assert cli.main(["device", "--port", port, "start"]) == 0       # a log block before the reply is skipped
    assert "ok started" in capsys.readouterr().out
    assert cli.main(["device", "--port", port, "set", "bogus", "1"]) == 1
    assert "unknown parameter" in capsys.readouterr().err
    assert cli.main(["device", "--port", port, "raw", "frobnicate", "now"]) == 1
    assert r.lines[-1] == "frobnicate now"


def test_calibration_values_sent_with_device_class(pty_dev):
    m, port = pty_dev
    r = Responder(m)
    r.start()
    from strapdown.commands.calibrate import send
    sent = send({"gyro_bias_lsb": [120, -45, 30], "mag_soft_iron_q14": [16384, 0, 0, 0, 16384, 0, 0, 0, 16384]}, port)
    assert sent[:3] == ["gyro_bias_x", "gyro_bias_y", "gyro_bias_z"] and sent[-1] == "soft_iron"
    assert "set gyro_bias_y -45" in r.lines and "set mag_si_xx 1.0000" in r.lines and r.lines[-1] == "save"


def test_timeout_and_usage_errors(pty_dev, capsys, tmp_path):
    m, port = pty_dev
    Responder(m, silent=True).start()
    assert cli.main(["device", "--port", port, "--timeout", "0.3", "status"]) == 1
    assert "no reply" in capsys.readouterr().err
    assert cli.main(["device", "--port", port, "set", "x"]) == 1
    assert "usage" in capsys.readouterr().err
    assert cli.main(["device", "--port", str(tmp_path / "nope"), "status"]) == 1
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(DeviceError):
        Device(str(f))

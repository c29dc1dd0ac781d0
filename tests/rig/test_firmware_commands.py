"""Text commands on the firmware's serial line (docs/commands.md): calibration, status,
start/stop with an END block; replies never break the block stream."""

import numpy as np
import pytest
from test_firmware_helpers import read, run, text_lines


@pytest.fixture(scope="module")
def cmd_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("fw")
    uart = d / "uart-in.txt"
    uart.write_text(
        "@0.05 calibrate static\n@1.3 calibrate stop\n@1.4 get gyro_bias_x\n"
        "@1.5 get accel_offset_z\n@1.6 start\n@2.6 status\n@3.2 stop\n"
    )
    return run(d, "cmd", "static", seconds=3.5, uart_in=str(uart))


def _reply(lines, prefix):
    hits = [l for l in lines if l.startswith(prefix)]
    assert hits, f"no {prefix!r} line in {lines}"
    return hits[0]


def test_static_calibration_goes_into_the_next_run(cmd_run):
    lines = text_lines(cmd_run)
    _reply(lines, "ok calibrate static")
    bias_x = int(_reply(lines, "ok gyro_bias_x").split()[-1])
    acc_z = int(_reply(lines, "ok accel_offset_z").split()[-1])
    log = read(cmd_run)
    s = log.header.settings
    assert s["gyro_bias_lsb"][0] == bias_x and s["accel_offset_lsb"][2] == acc_z
    # the scenario's gyro bias as seen in the raw log (paper §3.1: mean at rest)
    assert bias_x == pytest.approx(np.mean(log.records["gyro"][:, 0]), abs=3)
    # z points down (body FRD at rest reads -1 g): offset = mean + 1 g
    assert acc_z == pytest.approx(np.mean(log.records["accel"][:, 2]) + 16384, abs=8)


def test_status_and_stop(cmd_run):
    lines = text_lines(cmd_run)
    _reply(lines, "ok status")
    st = _reply(lines, "# ram_free")
    fields = st.split()
    kv = dict(zip(fields[1::2], fields[2::2]))
    assert int(kv["ram_untouched"]) > 64
    assert 0 < int(kv["load_permille"]) < 1000
    _reply(lines, "ok stop")
    log = read(cmd_run)
    assert log.integrity.stopped_cleanly
    assert log.integrity.bad_blocks == [] and log.integrity.lost_samples == 0


def test_command_burst_while_logging_never_acts_on_a_merged_line(tmp_path):
    """Lines sent back to back while blocks go out overrun the 32-byte RX ring; a line that
    lost bytes is answered `err input overrun` and never executed (a merged line must not
    turn into another command), and a line after a pause is answered normally."""
    uart = tmp_path / "uart-in.txt"
    burst = ["get autostart_s", "get dlpf", "version", "get baud"] * 3
    script = ["@0.1 start"]
    for t in (1.0, 1.37, 1.71):
        script += [f"@{t} {l}" for l in burst]
    script += ["@2.6 get autostart_s", "@2.8 stop"]
    uart.write_text("\n".join(script) + "\n")
    res = run(tmp_path, "burst", "static", seconds=3.2, uart_in=str(uart))
    lines = text_lines(res)
    replies = [l for l in lines if l.startswith(("ok ", "err "))]
    errs = [l for l in replies if l.startswith("err ")]
    assert errs, "the burst did not overrun the RX ring: the test does not test anything"
    assert all(l == "err input overrun" for l in errs), errs
    n_sent = 2 + 3 * len(burst) + 1
    assert len(replies) <= n_sent
    # the line after the pause is a clean command again, and logging was never disturbed
    assert replies[-2].startswith("ok autostart_s"), replies[-4:]
    assert replies[-1] == "ok stop"
    log = read(res)
    assert log.integrity.lost_samples == 0 and log.integrity.stopped_cleanly

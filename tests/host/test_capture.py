"""strapdown capture against pseudo-terminals: garbage, text, torn and duplicated blocks,
a disconnect with reconnection; the output must be an SD-identical log."""

import os
import subprocess
import sys
import threading
import time
import tty

import numpy as np

from strapdown import cli, read_log
from strapdown.log import writer as logwriter


def _stop(cap):
    """The capture process is gone (killed if it still runs) and its reader thread joined."""
    if cap.proc.poll() is None:
        cap.proc.kill()
        cap.proc.wait()
    cap.th.join(timeout=5)


def blocks_of(n=30, seed=1):
    rec = logwriter.make_records(n * 10, seed=seed)
    data = logwriter.make_log(rec)
    return [data[i : i + 512] for i in range(0, len(data), 512)]  # header + n data blocks


def new_pty():
    m, s = os.openpty()
    tty.setraw(s)
    return m, s, os.ttyname(s)


def point(link, target):
    tmp = link + ".tmp"
    if os.path.lexists(tmp):
        os.remove(tmp)
    os.symlink(target, tmp)
    os.replace(tmp, link)


class Capturing:
    """strapdown capture in a subprocess; stderr lines collected by a thread."""

    def __init__(self, port, out, *extra):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "strapdown.cli", "capture", "--port", port, "-o", out, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.err = []
        self.th = threading.Thread(
            target=lambda: self.err.extend(iter(self.proc.stderr.readline, "")), daemon=True
        )
        self.th.start()

    def finish(self, timeout=30):
        """Waits for the process; returns its stdout. stderr stays with the reader thread
        (communicate() would race it for the last lines, e.g. "did not come back")."""
        self.proc.wait(timeout=timeout)  # (its stdout is a short summary: no pipe stall)
        self.th.join(timeout=timeout)
        return self.proc.stdout.read()

    def wait_for(self, text, timeout=30):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if any(text in ln for ln in self.err):
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"capture never printed {text!r}: {self.err}")


def test_capture_file_input_with_garbage_matches_sd_log(tmp_path, capsys):
    blk = blocks_of(12)
    rng = np.random.default_rng(0)
    stream = b"boot: strapdown fw\n" + blk[0] + b"ok start\n"
    for i, b in enumerate(blk[1:]):
        if i == 3:
            stream += (
                bytes(rng.integers(0, 256, 700, dtype=np.uint8)) + b"SDLD" + b"\x00" * 40
            )  # garbage, fake magic
        if i == 5:
            bad = bytearray(b)
            bad[200] ^= 0xFF  # CRC fails: dropped
            stream += bytes(bad)
            continue
        if i == 7:
            stream += b + b  # duplicate
            continue
        stream += b
    stream += b[:300]  # torn last block
    src = tmp_path / "stream.bin"
    src.write_bytes(stream)
    out = tmp_path / "cap.bin"
    assert cli.main(["capture", "--port", str(src), "-o", str(out)]) == 0
    msg = capsys.readouterr().out
    expect = blk[0] + b"".join(b for i, b in enumerate(blk[1:]) if i != 5)
    assert out.read_bytes() == expect
    assert "1 lost blocks" in msg and "1 duplicates" in msg
    log = read_log(str(out))
    assert log.integrity.sequence_gaps == [(4, 1)] and not log.integrity.bad_blocks


def test_capture_pty_survives_disconnect(tmp_path):
    blk = blocks_of(40, seed=2)
    link = str(tmp_path / "ttyFAKE")
    m1, s1, p1 = new_pty()
    point(link, p1)
    out = str(tmp_path / "cap.bin")
    cap = Capturing(
        link,
        out,
        "--blocks",
        "39",
        "--reconnect-s",
        "20",
        "--idle-s",
        "20",
        "--show-text",
        "--baud",
        "115200",
    )
    try:
        cap.wait_for("capture: reading")  # the port is open (pyserial flushes on open)
        os.write(m1, b"\x00\xffnoise\n" + blk[0] + b"ok logging\n" + b"".join(blk[1:20]) + blk[20][:100])
        cap.wait_for("device: ok logging")
        time.sleep(0.5)
        os.close(m1)  # unplug: block 20 is torn
        os.close(s1)
        cap.wait_for("disconnected")
        m2, s2, p2 = new_pty()
        point(link, p2)  # the device comes back (udev link)
        cap.wait_for("reopened")
        os.write(m2, b"\x13garbage" + b"".join(blk[21:]))
        stdout = cap.finish(30)
    finally:
        _stop(cap)
    stderr = "".join(cap.err)
    os.close(m2)
    os.close(s2)
    assert cap.proc.returncode == 0, stderr
    assert "disconnected" in stderr and "device: ok logging" in stderr
    assert "1 lost blocks" in stdout and "1 reconnects" in stdout
    data = open(out, "rb").read()
    assert data == blk[0] + b"".join(blk[1:20]) + b"".join(blk[21:])
    log = read_log(out)
    assert len(log.records) == 390 and log.integrity.sequence_gaps == [(18, 1)]


def test_capture_errors(tmp_path, capsys):
    assert cli.main(["capture", "--port", str(tmp_path / "nope"), "-o", str(tmp_path / "x.bin")]) == 1
    assert "cannot open" in capsys.readouterr().err
    src = tmp_path / "text.bin"
    src.write_bytes(b"just text\n")
    assert cli.main(["capture", "--port", str(src), "-o", str(tmp_path / "x.bin")]) == 1
    assert "no log block" in capsys.readouterr().err


# ---- gaps: missing start, garbage holding the magic, torn block across a reconnect


def feed(cap_path, data, chunk=1):
    """capture's own parser + writer over `data` in `chunk`-byte reads (a magic split across reads)."""
    from strapdown.serial_link import Capture, StreamParser

    cap, parser = Capture(cap_path), StreamParser()
    for i in range(0, len(data), chunk):
        for kind, val in parser.feed(data[i : i + chunk]):
            if kind == "block":
                cap.block(val)
    cap.close()
    return cap


def test_capture_started_mid_run_flags_missing_header_and_first_blocks(tmp_path, capsys):
    blk = blocks_of(10, seed=3)
    src = tmp_path / "late.bin"
    src.write_bytes(blk[1][200:] + b"ok\n" + b"".join(blk[4:]))  # the stream starts inside seq 0
    out = tmp_path / "cap.bin"
    assert cli.main(["capture", "--port", str(src), "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "3 missing at the start" in cap.out
    assert "FIRST DATA BLOCK MISSING" in cap.err and "starts at seq 3" in cap.err
    assert "no header block" in cap.err
    assert out.read_bytes() == b"".join(blk[4:])
    log = read_log(str(out))
    rep = log.integrity
    assert rep.header_missing and rep.first_seq == 3 and rep.missing_first_blocks == 3 and not rep.ok
    assert "header block missing" in rep.summary() and "first 3 data block(s)" in rep.summary()
    assert cli.main(["verify", str(out), "--no-replay"]) == 1
    text = capsys.readouterr().out
    assert "FAIL  header" in text and "MISSING" in text
    assert "FAIL  sequence" in text and "FIRST DATA BLOCK MISSING" in text


def test_capture_header_but_first_data_block_torn(tmp_path, capsys):
    blk = blocks_of(6, seed=4)
    src = tmp_path / "s.bin"
    src.write_bytes(blk[0] + blk[1][:300] + b"\n# mpu lost\n" + b"".join(blk[2:]))
    out = tmp_path / "cap.bin"
    assert cli.main(["capture", "--port", str(src), "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "0 lost blocks, 1 missing at the start" in cap.out and "starts at seq 1" in cap.err
    assert "no header block" not in cap.err
    log = read_log(str(out))
    assert log.integrity.header_ok and log.integrity.missing_first_blocks == 1
    assert len(log.records) == 50


def test_capture_garbage_with_magic_overlapping_real_blocks(tmp_path):
    """False magics (alone, with a plausible block header, with a valid-looking header magic)
    whose 512-byte window overlaps the next real block, and a magic split across reads."""
    blk = blocks_of(8, seed=5)
    fake_data = b"SDLD" + blk[2][4:100]  # a real block's first bytes: CRC cannot match
    fake_hdr = b"SDLH\x01\x00" + b"\x00" * 30
    stream = (
        b"SDL"
        + blk[0]
        + b"SDLD"
        + blk[1]
        + fake_data
        + blk[2]
        + fake_hdr
        + blk[3]
        + b"SDLDSDLH"
        + blk[4]
        + blk[5][:511]
        + blk[6]
        + b"SD"
        + blk[7]
        + b"LD"
    )
    for chunk in (1, 7, 512, 100000):
        cap = feed(str(tmp_path / f"c{chunk}.bin"), stream, chunk)
        got = (tmp_path / f"c{chunk}.bin").read_bytes()
        assert got == b"".join(blk[:5]) + blk[6] + blk[7], chunk  # block 5 torn: the only loss
        assert cap.lost_blocks == 1 and cap.missing_first_blocks == 0 and cap.duplicates == 0
    log = read_log(str(tmp_path / "c1.bin"))
    assert log.integrity.sequence_gaps == [(3, 1)] and not log.integrity.bad_blocks  # blk[5] = seq 4


def test_capture_new_run_after_reset_goes_to_new_file(tmp_path, capsys):
    a = blocks_of(5, seed=6)
    rec = logwriter.make_records(30, seed=7)
    b = logwriter.make_log(rec, run_number=2)
    b = [b[i : i + 512] for i in range(0, len(b), 512)]
    src = tmp_path / "s.bin"
    src.write_bytes(b"".join(a) + b"# strapdown boot\n" + b"".join(b))
    out = tmp_path / "cap.bin"
    assert cli.main(["capture", "--port", str(src), "-o", str(out)]) == 0
    assert "0 missing at the start" in capsys.readouterr().out
    assert out.read_bytes() == b"".join(a)
    assert (tmp_path / "cap.run1.bin").read_bytes() == b"".join(b)
    assert read_log(str(tmp_path / "cap.run1.bin")).header.run_number == 2


def test_capture_pty_torn_block_across_reconnect_and_device_reset(tmp_path):
    """Disconnect mid-block; after the replug the tail of that block arrives first (buffered
    by the USB bridge) then the run goes on; a second replug follows a board reset (new run).
    Nothing complete is lost, the torn block is the only gap, the new run gets its own file."""
    blk = blocks_of(20, seed=8)
    rec = logwriter.make_records(40, seed=9)
    run2 = logwriter.make_log(rec, run_number=2)
    link = str(tmp_path / "ttyFAKE")
    out = str(tmp_path / "cap.bin")
    ptys = [new_pty()]
    point(link, ptys[0][2])
    cap = Capturing(link, out, "--reconnect-s", "20", "--idle-s", "3", "--baud", "115200")
    try:
        cap.wait_for("capture: reading")
        os.write(ptys[-1][0], b"".join(blk[:11]) + blk[11][:333])
        cap.wait_for("reading")
        time.sleep(0.5)
        for fd in ptys[-1][:2]:
            os.close(fd)
        cap.wait_for("disconnected")
        ptys.append(new_pty())
        point(link, ptys[-1][2])
        cap.wait_for("reopened")
        os.write(ptys[-1][0], blk[11][333:] + b"".join(blk[12:16]))
        time.sleep(0.5)
        for fd in ptys[-1][:2]:
            os.close(fd)
        t0 = time.monotonic()
        while sum("reopened" in ln for ln in cap.err) < 1 or sum("disconnected" in ln for ln in cap.err) < 2:
            if time.monotonic() - t0 > 20:
                break
            time.sleep(0.05)
        ptys.append(new_pty())
        point(link, ptys[-1][2])
        while sum("reopened" in ln for ln in cap.err) < 2 and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        os.write(ptys[-1][0], b"# strapdown boot\n" + run2)
        stdout = cap.finish(30)
    finally:
        _stop(cap)
    for fd in ptys[-1][:2]:
        os.close(fd)
    stderr = "".join(cap.err)
    assert cap.proc.returncode == 0, stderr
    assert (
        "2 reconnects" in stdout and "1 lost blocks" in stdout and "0 missing at the start" in stdout
    ), stdout
    assert open(out, "rb").read() == b"".join(blk[:11]) + b"".join(blk[12:16])
    assert open(str(tmp_path / "cap.run1.bin"), "rb").read() == run2
    log = read_log(out)
    assert (
        log.integrity.sequence_gaps == [(9, 1)] and log.integrity.missing_first_blocks == 0
    )  # blk[11] = seq 10


def test_capture_port_never_comes_back_keeps_data(tmp_path):
    blk = blocks_of(6, seed=10)
    link = str(tmp_path / "ttyFAKE")
    out = str(tmp_path / "cap.bin")
    m, s, p = new_pty()
    point(link, p)
    cap = Capturing(link, out, "--reconnect-s", "1", "--baud", "115200")
    try:
        cap.wait_for("capture: reading")
        os.write(m, b"".join(blk[:4]) + blk[4][:100])
        # unplug only after the capture has taken the four whole blocks (a fixed pause
        # lost them on a loaded machine: the pty's buffer goes with its close)
        t0 = time.monotonic()
        while (
            not os.path.exists(out) or os.path.getsize(out) < 4 * len(blk[0])
        ) and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        time.sleep(0.2)  # the torn tail read too, normally
        os.close(m)
        os.close(s)
        os.remove(link)  # unplugged for good
        cap.finish(30)
    finally:
        _stop(cap)
    assert cap.proc.returncode == 0
    assert "did not come back" in "".join(cap.err)
    assert open(out, "rb").read() == b"".join(blk[:4])


def _answer_backend(master, backend, stop):
    """A board that sends no log block and answers 'get backend'."""
    buf = b""
    import select

    while not stop.is_set():
        r, _, _ = select.select([master], [], [], 0.1)
        if not r:
            continue
        try:
            buf += os.read(master, 1024)
        except OSError:
            return
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            if line.strip() == b"get backend":
                os.write(master, f"ok backend {backend}\n".encode())


def test_capture_without_log_bytes_says_backend_sd_and_how_to_stream(tmp_path):
    for backend, want in (("sd", "set backend both save"), ("serial", "not logging")):
        m, s, p = new_pty()
        stop = threading.Event()
        th = threading.Thread(target=_answer_backend, args=(m, backend, stop), daemon=True)
        th.start()
        cap = Capturing(p, str(tmp_path / "x.bin"), "--no-data-s", "0.5", "--seconds", "3")
        try:
            cap.finish()
        finally:
            _stop(cap)
            stop.set()
            th.join(2)
            os.close(s)
            os.close(m)
        err = "".join(cap.err)
        assert "no log block in 0.5 s" in err and want in err, err
        assert cap.proc.returncode == 1 and "no log block received" in err

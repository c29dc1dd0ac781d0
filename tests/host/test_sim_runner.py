"""strapdown.sim.run and `strapdown sim` plumbing against a stand-in rig (no simavr):
command line, outputs, log extraction from a noisy serial stream, report, clear errors."""

import json
import os
import stat
import subprocess
import sys
import zlib

import pytest

from strapdown import cli, sim
from strapdown.log import iter_blocks
from strapdown.sim import runner


def block(magic, seq, fill=0):
    b = bytearray(512)
    b[0:4] = magic
    b[4:8] = seq.to_bytes(4, "little")
    b[8:12] = (seq * 10).to_bytes(4, "little")
    b[16] = 10
    b[28:508] = bytes([fill]) * 480
    b[508:512] = zlib.crc32(bytes(b[:508])).to_bytes(4, "little")
    return bytes(b)


FAKE_RIG = r"""#!{python}
import json, os, sys, zlib
a = sys.argv[1:]
opt = {{}}
i = 0
faults = []
while i < len(a):
    if a[i] == "--fault":
        faults.append(a[i + 1])
    else:
        opt[a[i]] = a[i + 1]
    i += 2
out = opt["--out"]
with open(os.path.join(out, "argv.json"), "w") as fh:
    json.dump(sys.argv[1:], fh)
def block(magic, seq, fill=0):
    b = bytearray(512); b[0:4] = magic; b[4:8] = seq.to_bytes(4, "little")
    b[8:12] = (seq * 10).to_bytes(4, "little"); b[16] = 10
    b[28:508] = bytes([fill]) * 480
    b[508:512] = zlib.crc32(bytes(b[:508])).to_bytes(4, "little"); return bytes(b)
s = float(opt["--seconds"])
for k in range(3):
    print(f"t={{s * (k + 1) / 3:.1f}} s", file=sys.stderr, flush=True)
bad = bytearray(block(b"SDLD", 99)); bad[100] ^= 1
with open(os.path.join(out, "serial.bin"), "wb") as fh:
    fh.write(b"strapdown boot\n" + block(b"SDLH", 0) + b"ok start\n" + block(b"SDLD", 0, 1)
             + b"\x00garbage" + bytes(bad) + block(b"SDLD", 1, 2) + block(b"SDLD", 2, 3)[:300])
    if "reboot" in faults:
        fh.write(block(b"SDLH", 0) + block(b"SDLD", 0, 9))
if "--sd-image" in opt:
    import subprocess
    lp = os.path.join(out, "card-log.bin")
    with open(lp, "wb") as fh:
        fh.write(block(b"SDLH", 0) + block(b"SDLD", 0, 7) + block(b"SDLD", 1, 8))
    subprocess.run(["mcopy", "-i", opt["--sd-image"], lp, "::LOG00003.BIN"], check=True)
rep = {{"sim_seconds": s, "wall_seconds": s / 4, "speed_ratio": 4.0, "cpu_load": 0.31,
        "pins": {{"acquire": {{"pulses": 250, "mean_cycles": 9000, "max_cycles": 9500, "high_cycles": 2250000}},
                 "busy": {{"pulses": 250, "fraction": 0.31}}}},
        "mpu": {{"first_sample_s": 0.25, "sample_period_s": 0.004}}, "faults": faults}}
with open(os.path.join(out, "rig-report.json"), "w") as fh:
    json.dump(rep, fh)
sys.exit(int(opt.get("--mpu-ppm", "0")) and 3)
"""


@pytest.fixture
def fake(tmp_path):
    rig = tmp_path / "fake-rig"
    rig.write_text(FAKE_RIG.format(python=sys.executable))
    rig.chmod(rig.stat().st_mode | stat.S_IEXEC)
    fw = tmp_path / "fw.elf"
    fw.write_bytes(b"\x7fELF fake")
    return rig, fw


def test_extract_logs_resynchronises_on_magic_and_crc(tmp_path):
    data = (
        b"hello\n"
        + block(b"SDLD", 7)
        + block(b"SDLH", 0)
        + b"ok\n"
        + block(b"SDLD", 0)
        + b"x" * 37
        + block(b"SDLD", 1)[:-1]
        + b"\n"
        + block(b"SDLD", 2)
        + block(b"SDLH", 0)
        + block(b"SDLD", 0, 5)
        + block(b"SDLD", 1)[:200]
    )
    p = tmp_path / "serial.bin"
    p.write_bytes(data)
    logs = runner.extract_logs(p, tmp_path)
    assert [os.path.basename(x) for x in logs] == ["log.bin", "log-2.bin"]
    one = (tmp_path / "log.bin").read_bytes()
    assert one == block(b"SDLH", 0) + block(b"SDLD", 0) + block(b"SDLD", 2)  # damaged block 1 dropped
    assert (tmp_path / "log-2.bin").read_bytes() == block(b"SDLH", 0) + block(b"SDLD", 0, 5)
    assert (tmp_path / "serial-text.txt").read_text().splitlines()[:2] == ["hello", "ok"]


def test_scan_blocks_gives_offsets():
    data = b"abc" + block(b"SDLH", 0) + b"\n" + block(b"SDLD", 0)
    assert [o for o, _ in iter_blocks(data)] == [3, 516]


def test_run_with_stand_in_rig(tmp_path, fake):
    rig, fw = fake
    out = tmp_path / "out"
    res = sim.run(
        "paper",
        seconds=2,
        seed=3,
        out_dir=out,
        firmware=fw,
        rig=rig,
        faults=["sd-stall:t=1,ms=250"],
        mag="qmc",
        mpu_whoami="0x70",
        baro=False,
    )
    for f in ("scenario.rigin", "truth.npz", "serial.bin", "rig-report.json", "report.txt", "log.bin"):
        assert (out / f).is_file(), f
    argv = json.loads((out / "argv.json").read_text())
    assert argv[:2] == ["--firmware", str(fw)]
    for pair in (
        ["--input", str(out / "scenario.rigin")],
        ["--out", str(out)],
        ["--seconds", "2"],
        ["--mag", "qmc"],
        ["--mpu-whoami", "0x70"],
        ["--baro", "none"],
        ["--sd", "none"],
        ["--fault", "sd-stall:t=1,ms=250"],
        ["--uart-in", str(out / "uart-in.txt")],
    ):
        i = argv.index(pair[0])
        assert argv[i : i + 2] == pair
    assert res.returncode == 0
    assert (out / "uart-in.txt").read_text() == "@0.05 start\n"
    assert (out / "log.bin").stat().st_size == 3 * 512  # header + 2 good data blocks
    assert res.log_path == str(out / "log.bin")
    assert res.report["speed_sim_per_wall"] == 4.0
    assert res.rig_report["mpu"]["first_sample_s"] == 0.25
    text = (out / "report.txt").read_text()
    assert "speed: 4 simulated s per wall s" in text
    assert "CPU load (D6 busy fraction): 0.31" in text
    assert "acquire" in text and "9000" in text
    assert "lost samples" in text
    tr = sim.read_truth(res.truth_path)
    assert tr.meta["scenario"] == "paper" and tr.meta["seed"] == 3


def test_run_autostart_and_own_uart_input(tmp_path, fake):
    rig, fw = fake
    sim.run("static", seconds=1, out_dir=tmp_path / "a", firmware=fw, rig=rig, start="autostart")
    assert "--uart-in" not in json.loads((tmp_path / "a" / "argv.json").read_text())
    mine = tmp_path / "cmds.txt"
    mine.write_text("@1 status\n")
    sim.run("static", seconds=1, out_dir=tmp_path / "b", firmware=fw, rig=rig, uart_in=mine)
    argv = json.loads((tmp_path / "b" / "argv.json").read_text())
    assert argv[argv.index("--uart-in") + 1] == str(mine)
    with pytest.raises(runner.SimError, match="start must be"):
        sim.run("static", seconds=1, out_dir=tmp_path / "c", firmware=fw, rig=rig, start="now")


def test_run_reports_reboots_and_rig_failures(tmp_path, fake):
    rig, fw = fake
    res = sim.run("static", seconds=1, out_dir=tmp_path / "a", firmware=fw, rig=rig, faults=["reboot"])
    assert len(res.extra_logs) == 1 and res.extra_logs[0].endswith("log-2.bin")
    res = sim.run("static", seconds=1, out_dir=tmp_path / "b", firmware=fw, rig=rig, mpu_ppm=3)
    assert res.returncode == 3
    assert "NOT 0" in (tmp_path / "b" / "report.txt").read_text()


def test_run_errors_are_clear(tmp_path, fake):
    rig, fw = fake
    with pytest.raises(runner.SimError, match="firmware .* not found"):
        sim.run("static", seconds=1, out_dir=tmp_path, firmware=tmp_path / "nope.elf", rig=rig)
    with pytest.raises(runner.SimError, match="rig binary .* not found"):
        sim.run("static", seconds=1, out_dir=tmp_path, firmware=fw, rig=tmp_path / "nope")
    with pytest.raises(runner.SimError, match="unknown scenario"):
        sim.run("nope", out_dir=tmp_path, firmware=fw, rig=rig)
    silent = tmp_path / "silent-rig"
    silent.write_text(
        f"#!{sys.executable}\nimport sys\nprint('boom: cannot load ELF', file=sys.stderr)\nsys.exit(2)\n"
    )
    silent.chmod(0o755)
    with pytest.raises(runner.SimError, match="exited with 2.*\n.*boom"):
        sim.run("static", seconds=1, out_dir=tmp_path, firmware=fw, rig=silent)


def test_stale_artefact_is_reported_not_silently_rebuilt(tmp_path):
    root = tmp_path
    (root / "src").mkdir()
    art = root / "out.elf"
    art.write_bytes(b"x")
    src = root / "src" / "main.cpp"
    src.write_text("int main(){}")
    os.utime(art, (1000, 1000))
    with pytest.raises(runner.SimError, match=r"out.elf is older than src/main.cpp; run `make firmware`"):
        runner._ensure_built("firmware", art, [root / "src"], root, build=False)
    os.utime(art, None)
    os.utime(src, (1000, 1000))
    assert runner._ensure_built("firmware", art, [root / "src"], root, build=False) == art


def test_cli_sim(tmp_path, fake, capsys):
    rig, fw = fake
    rc = cli.main(
        [
            "sim",
            "taps",
            "--seconds",
            "2",
            "--seed",
            "5",
            "--firmware",
            str(fw),
            "--rig",
            str(rig),
            "-o",
            str(tmp_path / "o"),
            "--no-progress",
            "--json",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "taps" and out["seed"] == 5
    assert (tmp_path / "o" / "log.bin").is_file()


@pytest.mark.parametrize(
    "argv,code,msg",
    [
        (["sim", "nope", "-o", "x"], 1, "unknown scenario 'nope'"),
        (["sim", "paper"], 1, "-o DIR"),
        (["sim"], 1, "give a SCENARIO"),
        (["sim", "paper", "-o", "x", "--seconds", "-2"], 2, "seconds must be > 0"),
        (["sim", "paper", "-o", "x", "--mpu-whoami", "zz"], 2, "expected 0x68"),
        (["sim", "paper", "-o", "x", "--mag", "abc"], 2, "invalid choice"),
    ],
)
def test_cli_errors(argv, code, msg, capsys):
    if code == 2:
        with pytest.raises(SystemExit) as e:
            cli.main(argv)
        assert e.value.code == 2
    else:
        assert cli.main(argv) == code
    assert msg in capsys.readouterr().err


def test_cli_help_and_list():
    r = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "sim", "--help"], capture_output=True, text=True
    )
    assert r.returncode == 0 and "SCENARIO" in r.stdout and "--fault" in r.stdout
    r = subprocess.run(
        [sys.executable, "-m", "strapdown.cli", "sim", "--list"], capture_output=True, text=True
    )
    assert r.returncode == 0
    for name in sim.scenario_names():
        assert name in r.stdout


@pytest.mark.skipif(
    not (
        runner.shutil.which("mcopy")
        and (
            runner.shutil.which("mkfs.vfat")
            or os.path.exists("/sbin/mkfs.vfat")
            or os.path.exists("/usr/sbin/mkfs.vfat")
        )
    ),
    reason="mtools / dosfstools not installed",
)
def test_run_with_sd_card_takes_the_log_from_the_fat_image(tmp_path, fake):
    rig, fw = fake
    res = sim.run("static", seconds=1, out_dir=tmp_path, firmware=fw, rig=rig, sd=True)
    argv = json.loads((tmp_path / "argv.json").read_text())
    assert argv[argv.index("--sd-image") + 1] == str(tmp_path / "sd.img")
    assert res.log_path == str(tmp_path / "sd-log.bin")
    assert (tmp_path / "sd-log.bin").read_bytes() == block(b"SDLH", 0) + block(b"SDLD", 0, 7) + block(
        b"SDLD", 1, 8
    )
    assert (tmp_path / "log.bin").is_file()  # the serial stream is extracted too


def test_stale_artefact_is_rebuilt_visibly(tmp_path, capfd):
    root = tmp_path
    (root / "src").mkdir()
    (root / "src" / "main.cpp").write_text("int main(){}")
    (root / "Makefile").write_text("firmware:\n\t@echo building-the-firmware\n\t@touch out.elf\n")
    art = root / "out.elf"
    assert runner._ensure_built("firmware", art, [root / "src"], root, build=True) == art
    err = capfd.readouterr().err
    assert "out.elf is missing: running `make firmware`" in err and "building-the-firmware" in err
    (root / "Makefile").write_text("firmware:\n\t@exit 3\n")
    os.utime(art, (1000, 1000))
    with pytest.raises(runner.SimError, match=r"`make firmware` failed \(exit 2\)"):
        runner._ensure_built("firmware", art, [root / "src"], root, build=True)

"""Run the firmware in the virtual rig on a scenario and collect the outputs.

Builds nothing silently: when the firmware ELF or the rig binary is missing or older than
its sources, it says so on stderr and runs `make firmware` / `make rig` visibly.
Outputs in DIR: scenario.rigin, truth.npz, serial.bin, pins.bin, rig-report.json (the
rig's), log.bin (the log extracted from the serial stream, or from the SD image when the
firmware wrote one there), report.txt (human summary), rig-stderr.txt.
"""

from __future__ import annotations

import errno
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np
from tqdm import tqdm

from ..errors import UserError
from ..log import Log
from ..log.scanner import stream_events
from .scenarios import Scenario, make_scenario
from .truth import truth_at

BLOCK_SIZE = 512


class SimError(UserError):
    """The rig or firmware could not be located, built or run."""


@dataclass
class SimResult:
    out_dir: str
    log_path: Optional[str]  # None when no complete block was captured
    truth_path: str
    rigin_path: str
    serial_path: str
    rig_report_path: Optional[str]
    report: dict  # summary (also in report.txt); report["rig"] = rig-report.json
    returncode: int
    scenario: Optional[Scenario] = None
    extra_logs: List[str] = field(default_factory=list)  # later runs in the stream (reboots)

    @property
    def rig_report(self) -> dict:
        return self.report.get("rig", {})


# ---------------------------------------------------------------------------
# locating and building


def repo_root() -> Optional[Path]:
    """The checkout this package lives in (host/strapdown/sim/runner.py), if any."""
    env = os.environ.get("STRAPDOWN_ROOT")
    if env:
        return Path(env)
    p = Path(__file__).resolve().parents[3]
    if (p / "Makefile").is_file() and (p / "firmware").is_dir() and (p / "rig").is_dir():
        return p
    return None


def _newest(paths) -> tuple:
    best = (0.0, None)
    for base in paths:
        base = Path(base)
        if base.is_file():
            cands = [base]
        elif base.is_dir():
            cands = [
                p
                for p in base.rglob("*")
                if p.is_file() and p.suffix in (".c", ".cpp", ".h", ".hpp", ".S", ".mk", ".ino")
            ]
        else:
            cands = []
        for c in cands:
            m = c.stat().st_mtime
            if m > best[0]:
                best = (m, c)
    return best


def _say(msg: str) -> None:
    print(f"strapdown sim: {msg}", file=sys.stderr, flush=True)


def _ensure_built(target: str, artefact: Path, sources: Sequence[Path], root: Path, build: bool) -> Path:
    newest, src = _newest(sources)
    if artefact.is_file() and artefact.stat().st_mtime >= newest:
        return artefact
    why = (
        "is missing"
        if not artefact.is_file()
        else f"is older than {src.relative_to(root) if src else 'its sources'}"
    )
    rel = artefact.relative_to(root) if str(artefact).startswith(str(root)) else artefact
    if not build:
        raise SimError(f"{rel} {why}; run `make {target}` first (or pass the file explicitly)")
    _say(f"{rel} {why}: running `make {target}`")
    # output captured (the caller's sys.stderr may be a pytest capture without a file descriptor)
    proc = subprocess.run(
        ["make", "--no-print-directory", "-C", str(root), target],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    if proc.stdout:
        sys.stderr.write(proc.stdout)  # visible, as if make had written there itself
        sys.stderr.flush()
    if proc.returncode != 0 or not artefact.is_file():
        tail = "\n".join((proc.stdout or "").strip().splitlines()[-15:])
        raise SimError(f"`make {target}` failed (exit {proc.returncode}):\n{tail}")
    return artefact


def locate_firmware(firmware=None, build: bool = True) -> Path:
    if firmware:
        p = Path(firmware)
        if not p.is_file():
            raise SimError(f"firmware {firmware} not found")
        return p
    root = repo_root()
    if root is None:
        raise SimError("not in a Strapdown checkout: give the firmware ELF with --firmware")
    return _ensure_built(
        "firmware",
        root / "build" / "firmware" / "strapdown.elf",
        [
            root / "firmware" / "src",
            root / "firmware" / "lib" / "strapdown",
            root / "firmware" / "firmware.mk",
        ],
        root,
        build,
    )


def locate_rig(rig=None, build: bool = True) -> Path:
    rig = rig or os.environ.get("STRAPDOWN_RIG")
    if rig:
        p = Path(rig)
        if not p.is_file():
            raise SimError(f"rig binary {rig} not found")
        return p
    root = repo_root()
    if root is None:
        raise SimError("not in a Strapdown checkout: set STRAPDOWN_RIG to the strapdown-rig binary")
    srcs = [p for p in (root / "rig").glob("*") if p.is_file() and p.suffix in (".c", ".h", ".mk")]
    return _ensure_built("rig", root / "build" / "rig" / "strapdown-rig", srcs, root, build)


# ---------------------------------------------------------------------------
# log extraction from the serial stream


def _stream_events(data: bytes):
    """('block', bytes) / ('line', str) events of a serial stream: the one block scanner
    of strapdown.log (the host capture's too)."""
    return stream_events(data)


def extract_logs(serial_path, out_dir) -> List[str]:
    """Write each run in the serial stream (a header block and the data blocks after it)
    as a log file: DIR/log.bin, then DIR/log-2.bin ... after reboots or a new `start`.
    Blocks are found as the host capture finds them (magic + CRC-32; text, garbage and
    torn blocks skipped); the text lines go to DIR/serial-text.txt."""
    with open(serial_path, "rb") as fh:
        data = fh.read()
    runs: List[List[bytes]] = []
    lines: List[str] = []
    for kind, val in _stream_events(data):
        if kind == "line":
            lines.append(val)
        elif kind == "block":
            if val[:4] == b"SDLH":
                runs.append([val])
            elif runs:
                runs[-1].append(val)
    with open(os.path.join(out_dir, "serial-text.txt"), "w") as fh:
        fh.write("".join(line + "\n" for line in lines))
    paths = []
    for i, blocks in enumerate(runs):
        p = os.path.join(out_dir, "log.bin" if i == 0 else f"log-{i + 1}.bin")
        with open(p, "wb") as fh:
            fh.write(b"".join(blocks))
        paths.append(p)
    return paths


def _extract_sd_log(image: Path, out_dir: str) -> Optional[str]:
    """Copy the newest LOG*.BIN from a FAT image with mtools (no root), if any."""
    image = Path(image)
    if not shutil.which("mdir") or not image.is_file():
        return None
    try:
        listing = subprocess.run(
            ["mdir", "-b", "-i", str(image), "::"], capture_output=True, text=True, timeout=30
        ).stdout
    except (OSError, subprocess.TimeoutExpired):
        return None
    names = sorted(
        l.strip().lstrip(":/") for l in listing.splitlines() if re.search(r"LOG\d*\.BIN$", l.strip(), re.I)
    )
    if not names:
        return None
    dst = os.path.join(out_dir, "sd-log.bin")
    subprocess.run(["mcopy", "-o", "-i", str(image), f"::{names[-1]}", dst], capture_output=True)
    return dst if os.path.isfile(dst) else None


extract_sd_log = _extract_sd_log  # public name (reliability campaigns use it)


def make_sd_image(path: Path, size_mb: int = 2560, cluster_kib: int = 32) -> Path:
    """A FAT32 card image made with mkfs.vfat (dosfstools), as a user's card is formatted.

    The default is what the SD Association's formatter gives an SDHC card: FAT32 with
    32 KiB clusters (so the firmware's 256 MiB preallocation is 8,192 clusters, 64 FAT
    sectors per copy). FAT32 needs >= 65,525 clusters, hence 2.5 GiB; the file is sparse
    (~1 MB on disk). Small cluster sizes are allowed (tests of the allocator), but make
    the run start slow: the FAT chain of the preallocation is written at `start`.
    """
    with open(path, "wb") as fh:
        fh.truncate(size_mb * 1024 * 1024)
    mkfs = (
        shutil.which("mkfs.vfat")
        or shutil.which("mkfs.fat")
        or next((p for p in ("/usr/sbin/mkfs.vfat", "/sbin/mkfs.vfat") if os.path.exists(p)), None)
    )
    if mkfs is None:
        _say(f"warning: mkfs.vfat (dosfstools) not found: {path} stays unformatted")
        return path
    r = subprocess.run(
        [mkfs, "-F", "32", "-s", str(cluster_kib * 2), "-n", "STRAPDOWN", str(path)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise SimError(f"mkfs.vfat failed on {path}: {r.stderr.strip() or r.stdout.strip()}")
    return path


def sd_image_data(path, chunk_bytes: int = 64 << 20):
    """(offset, bytes) pieces of a (sparse) card image that hold data, 512-aligned, at
    most `chunk_bytes` each. Holes are skipped with SEEK_DATA / SEEK_HOLE; where the file
    system cannot tell, the whole file is read (in pieces)."""
    with open(path, "rb") as fh:
        fd = fh.fileno()
        size = os.fstat(fd).st_size
        off = 0
        while off < size:
            try:
                start = os.lseek(fd, off, os.SEEK_DATA)
                end = os.lseek(fd, start, os.SEEK_HOLE)
            except OSError as exc:
                if exc.errno == errno.ENXIO:  # no data after off
                    return
                start, end = off, size
            except AttributeError:  # pragma: no cover - no SEEK_DATA here
                start, end = off, size
            start -= start % 512
            end = min(size, end + (-end) % 512)
            fh.seek(start)
            while start < end:
                n = min(chunk_bytes, end - start)
                yield start, fh.read(n)
                start += n
            off = end


def copy_sd_image(src, dst) -> str:
    """Copy a (sparse) card image keeping its holes: a 2.5 GiB image stays ~1 MB."""
    try:
        subprocess.run(["cp", "--sparse=always", str(src), str(dst)], check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        shutil.copyfile(src, dst)
    return str(dst)


# ---------------------------------------------------------------------------
# running


_PROGRESS_RES = [
    re.compile(r"^progress\s+([0-9.]+)"),  # strapdown-rig --progress
    re.compile(r"(?:t|time|sim)\s*[=:]\s*([0-9.]+)\s*(?:/\s*([0-9.]+))?\s*s", re.I),
    re.compile(r"([0-9.]+)\s*/\s*([0-9.]+)\s*s\b"),
]


def _parse_progress(line: str) -> Optional[float]:
    for rx in _PROGRESS_RES:
        m = rx.search(line)
        if m:
            try:
                return float(m.group(1))
            except ValueError:
                return None
    return None


def _rig_command(rig: Path, fw: Path, rigin: str, out_dir: str, seconds: float, opts: dict) -> List[str]:
    cmd = [str(rig), "--firmware", str(fw), "--input", rigin, "--out", out_dir, "--seconds", f"{seconds:g}"]
    if opts.get("mpu_whoami") is not None:
        w = opts["mpu_whoami"]
        cmd += ["--mpu-whoami", w if isinstance(w, str) else f"0x{int(w):02x}"]
    if opts.get("mpu_ppm") is not None:
        cmd += ["--mpu-ppm", f"{float(opts['mpu_ppm']):g}"]
    if opts.get("mag") is not None:
        cmd += ["--mag", str(opts["mag"])]
    if opts.get("baro") is not None:
        cmd += ["--baro", "bmp180" if opts["baro"] in (True, "bmp180") else "none"]
    if opts.get("sd_image"):
        cmd += ["--sd-image", str(opts["sd_image"])]
    elif opts.get("sd") is False or opts.get("sd") == "none":
        cmd += ["--sd", "none"]
    if opts.get("sd_busy_us") is not None:
        cmd += ["--sd-busy-us", str(int(opts["sd_busy_us"]))]
    for k, flag in (("eeprom", "--eeprom"), ("uart_in", "--uart-in")):
        if opts.get(k):
            cmd += [flag, str(opts[k])]
    for f in opts.get("faults") or ():
        cmd += ["--fault", str(f)]
    if opts.get("rig_seed") is not None:
        cmd += ["--seed", str(int(opts["rig_seed"]))]
    if opts.get("progress"):
        cmd += ["--progress"]
    cmd += [str(a) for a in opts.get("extra_args") or ()]
    return cmd


def _run_rig(cmd: List[str], sim_seconds: float, out_dir: str, progress, timeout_s) -> tuple:
    errlog = open(os.path.join(out_dir, "rig-stderr.txt"), "w")
    t0 = time.monotonic()
    cpu0 = _children_cpu_s()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, errors="replace", bufsize=1
    )
    state = {"t": 0.0}

    def reader():
        for line in proc.stdout:
            errlog.write(line)
            errlog.flush()
            for piece in line.replace("\r", "\n").split("\n"):
                v = _parse_progress(piece)
                if v is not None:
                    state["t"] = v

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    bar = None
    if progress:
        bar = tqdm(
            total=round(sim_seconds, 1),
            unit="sim s",
            desc="rig",
            file=sys.stderr,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
            "[{elapsed}<{remaining}]",
            leave=False,
        )
    try:
        while True:
            try:
                proc.wait(timeout=0.25)
                break
            except subprocess.TimeoutExpired:
                pass
            if timeout_s and time.monotonic() - t0 > timeout_s:
                proc.kill()
                proc.wait()
                raise SimError(f"the rig did not finish within {timeout_s:g} s wall time (killed)")
            if bar is not None:
                bar.n = round(min(state["t"], sim_seconds), 1)
                bar.refresh()
    except KeyboardInterrupt:
        proc.kill()
        proc.wait()
        raise
    finally:
        th.join(timeout=5)
        errlog.close()
        if bar is not None:
            bar.n = bar.total if proc.returncode == 0 else bar.n
            bar.close()
    return proc.returncode, time.monotonic() - t0, _children_cpu_s() - cpu0


def _children_cpu_s() -> float:
    """User + system CPU time of finished children (the rig), robust to a busy machine."""
    try:
        import resource  # POSIX only: the rig runs on Linux, the package imports anywhere

        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime
    except (ImportError, OSError):  # pragma: no cover - not on POSIX
        return 0.0


def run(
    scenario,
    seconds: Optional[float] = None,
    seed: int = 0,
    out_dir="build/sim",
    *,
    firmware=None,
    rig=None,
    build: bool = True,
    faults: Sequence[str] = (),
    mag: Optional[str] = None,
    mpu_whoami=None,
    mpu_ppm=None,
    baro: Optional[bool] = None,
    sd: bool = False,
    sd_image=None,
    sd_busy_us=None,
    eeprom=None,
    uart_in=None,
    rig_seconds: Optional[float] = None,
    progress: Optional[bool] = None,
    start: str = "command",
    start_at_s: float = 0.05,
    timeout_s: Optional[float] = None,
    extra_args: Sequence[str] = (),
    scenario_options: Optional[dict] = None,
) -> SimResult:
    """Write DIR/scenario.rigin + DIR/truth.npz, run the rig with the firmware, extract
    DIR/log.bin and write DIR/report.txt. `scenario` is a name (make_scenario with
    seconds, seed and scenario_options) or a Scenario. `rig_seconds` (default: the
    scenario length) is the simulated time the rig runs. `progress` None = a bar when
    stderr is a terminal. `start`: "command" (default) sends `start` on the serial line at
    `start_at_s` (held by the rig until the firmware enables its receiver) so logging
    begins right after boot; "autostart" leaves it to the firmware's `autostart_s`
    (default 5 s); ignored when `uart_in` is given. Raises SimError when the rig cannot
    run or writes no report."""
    out_dir = str(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    if isinstance(scenario, Scenario):
        sc = scenario
    else:
        try:
            sc = make_scenario(str(scenario), seconds=seconds, seed=seed, **(scenario_options or {}))
        except ValueError as exc:
            raise SimError(str(exc)) from None
    rigin_path, truth_path = sc.write(out_dir)
    fw = locate_firmware(firmware, build)
    rig_bin = locate_rig(rig, build)
    if start not in ("command", "autostart"):
        raise SimError(f"start must be 'command' or 'autostart', got {start!r}")
    if uart_in is None and start == "command":
        uart_in = os.path.join(out_dir, "uart-in.txt")
        with open(uart_in, "w") as fh:
            fh.write(f"@{start_at_s:g} start\n")  # rig/README.md: UART input format
    opts = dict(
        faults=list(faults),
        mag=mag,
        mpu_whoami=mpu_whoami,
        mpu_ppm=mpu_ppm,
        baro=baro,
        sd_busy_us=sd_busy_us,
        eeprom=eeprom,
        uart_in=uart_in,
        extra_args=extra_args,
        rig_seed=int(seed) + 1,
    )  # probabilistic faults follow the scenario seed
    image = None
    if sd or sd_image:
        image = Path(sd_image) if sd_image else make_sd_image(Path(out_dir) / "sd.img")
        opts["sd_image"] = image
    else:
        opts["sd"] = "none"
    sim_s = float(rig_seconds if rig_seconds is not None else sc.seconds)
    for stale in (
        "serial.bin",
        "rig-report.json",
        "pins.bin",
        "log.bin",
        "log-*.bin",
        "sd-log.bin",
        "report.txt",
        "sim-summary.json",
        "serial-text.txt",
    ):
        for p in glob.glob(os.path.join(out_dir, stale)):  # outputs of an earlier run
            os.remove(p)
    if progress is None:
        progress = sys.stderr.isatty() and sim_s >= 5
    opts["progress"] = bool(progress)
    cmd = _rig_command(rig_bin, fw, rigin_path, out_dir, sim_s, opts)
    rc, wall_s, cpu_s = _run_rig(cmd, sim_s, out_dir, progress, timeout_s)

    rep_path = os.path.join(out_dir, "rig-report.json")
    rig_report = {}
    if os.path.isfile(rep_path):
        try:
            with open(rep_path) as fh:
                rig_report = json.load(fh)
        except ValueError as exc:
            raise SimError(f"rig-report.json is not valid JSON: {exc}") from None
    else:
        tail = _tail(os.path.join(out_dir, "rig-stderr.txt"))
        raise SimError(
            f"the rig {_exit_text(rc)} and wrote no rig-report.json"
            + (f":\n{tail}" if tail else " (no output)")
        )

    serial_path = os.path.join(out_dir, "serial.bin")
    logs = extract_logs(serial_path, out_dir) if os.path.isfile(serial_path) else []
    sd_log = _extract_sd_log(image, out_dir) if image is not None else None
    log_path = sd_log or (logs[0] if logs else None)
    summary = summarize(sc, rig_report, log_path, wall_s, rc, cmd, logs, sd_log, cpu_s)
    with open(os.path.join(out_dir, "report.txt"), "w") as fh:
        fh.write(format_report(summary))
    with open(os.path.join(out_dir, "sim-summary.json"), "w") as fh:
        json.dump({k: v for k, v in summary.items() if k != "rig"}, fh, indent=1, default=str)
    summary["rig"] = rig_report
    return SimResult(
        out_dir, log_path, truth_path, rigin_path, serial_path, rep_path, summary, rc, sc, logs[1:]
    )


def _exit_text(rc: int) -> str:
    if rc < 0:
        try:
            name = signal.Signals(-rc).name
        except ValueError:
            name = f"signal {-rc}"
        return f"was killed by {name}"
    return f"exited with {rc}"


def _tail(path, n=15) -> str:
    try:
        with open(path, errors="replace") as fh:
            return "".join(fh.readlines()[-n:]).rstrip()
    except OSError:
        return ""


# ---------------------------------------------------------------------------
# summary


def _find(d, *keys, default=None):
    """First present value among dotted key paths."""
    for k in keys:
        cur = d
        ok = True
        for part in k.split("."):
            if isinstance(cur, dict) and part in cur:
                cur = cur[part]
            else:
                ok = False
                break
        if ok:
            return cur
    return default


STAGES = (("acquire", "D3"), ("fusion", "D4"), ("storage", "D5"), ("busy", "D6"))


def cpu_load(rig_report: dict, t0_s: float, t1_s: float) -> Optional[float]:
    """CPU load of the firmware over [t0_s, t1_s] of simulated time: 1 - sleep / cycles
    over the whole 100 ms bins inside the window, from the rig's sleep_cycles_per_100ms.
    Exact to the cycle (interrupt entry and exit included, which the D6 pin misses by a
    few instructions each). None when the report has no bins or the window no whole bin."""
    bins = rig_report.get("sleep_cycles_per_100ms")
    width = rig_report.get("sleep_bin_cycles")
    f_cpu = rig_report.get("f_cpu_hz") or 16_000_000
    if not bins or not width:
        return None
    per_s = f_cpu / float(width)
    b0 = int(-(-t0_s * per_s // 1))  # first whole bin
    b1 = min(int(t1_s * per_s), len(bins))  # one past the last whole bin
    if b1 <= b0:
        return None
    return 1.0 - float(sum(bins[b0:b1])) / ((b1 - b0) * width)


# After each `start` the Kalman filter's covariance recursion runs every sample until its
# gain has converged (~7 s at 250 Hz, docs/filters.md section 7): the load is reported for
# that transient (0.5-7 s after the start) and for the steady state after it (from 8 s).
KF_TRANSIENT_S = 8.0
TRANSIENT_WINDOW_S = (0.5, 7.0)


def run_loads(rig_report: dict, start_s: float, end_s: float) -> tuple:
    """(steady, transient) CPU load of a run whose logging started at start_s (the log
    header's start time) and that ends at end_s, both in simulated seconds (cpu_load)."""
    steady = cpu_load(rig_report, start_s + KF_TRANSIENT_S, end_s)
    transient = cpu_load(rig_report, start_s + TRANSIENT_WINDOW_S[0], start_s + TRANSIENT_WINDOW_S[1])
    return steady, transient


def _stage_stats(rig_report: dict) -> dict:
    pins = _find(rig_report, "pins", "markers", "stages", default={}) or {}
    out = {}
    for name, pin in STAGES:
        st = None
        if isinstance(pins, dict):
            for key in (name, pin, pin.lower(), f"{pin}_{name}", f"{name}_{pin}"):
                if isinstance(pins.get(key), dict):
                    st = pins[key]
                    break
        elif isinstance(pins, list):
            for item in pins:
                if isinstance(item, dict) and (
                    item.get("name") in (name, pin) or item.get("pin") in (pin, pin[1:])
                ):
                    st = item
                    break
        if st is not None:
            out[name] = st
    return out


def _log_figures(log_path: Optional[str]) -> dict:
    if not log_path:
        return {"blocks": 0, "records": 0, "note": "no complete log block captured"}
    size = os.path.getsize(log_path)
    try:
        log = Log.open(log_path)
    except (UserError, OSError, ValueError) as exc:  # a damaged log: count blocks ourselves
        n = size // BLOCK_SIZE
        return {
            "blocks": n,
            "records_estimate": max(0, n - 1) * 10,
            "note": f"strapdown.read_log unavailable ({type(exc).__name__}: {exc})",
        }
    integ = log.integrity
    fig = {"blocks": size // BLOCK_SIZE, "records": int(len(log.records))}
    for attr in ("lost_samples", "fifo_overflows", "bad_blocks", "sequence_gaps", "missing_samples"):
        v = getattr(integ, attr, None)
        if v is not None and not callable(v):
            fig[attr] = v if isinstance(v, (int, float)) else (len(v) if hasattr(v, "__len__") else str(v))
    if len(log.sample_index):
        si = log.sample_index
        fig["sample_index_first"] = int(si[0])
        fig["sample_index_last"] = int(si[-1])
        fig["index_gap_samples"] = int((si[-1] - si[0] + 1) - len(si))
    return fig


def _truth_check(log_path: Optional[str], sc: Scenario, rig_report: dict) -> dict:
    """Records vs ground truth: alignment, and logged gyro/accel minus the truth (the mean is
    the sensor bias the error model drew; the rest is noise and quantization)."""
    if not log_path:
        return {}
    try:
        log = Log.open(log_path)
        if not len(log.records):
            return {}
        tr = truth_at(log, sc, rig_report)
        ok = ~np.isnan(tr["rate_dps"][:, 0])
        dg = np.asarray(log.gyro_dps)[ok] - tr["rate_dps"][ok]
        da = np.asarray(log.accel_g)[ok] - tr["specific_force_g"][ok]
        return {
            "alignment": tr["alignment"],
            "gyro_minus_truth_mean_dps": np.round(dg.mean(0), 4).tolist(),
            "gyro_minus_truth_std_dps": np.round(dg.std(0), 4).tolist(),
            "accel_minus_truth_mean_g": np.round(da.mean(0), 5).tolist(),
            "accel_minus_truth_std_g": np.round(da.std(0), 5).tolist(),
            "true_gyro_bias_body_dps": np.round(sc.meta["true_errors_body"]["gyro_bias_dps"], 4).tolist(),
            "true_accel_bias_body_g": np.round(sc.meta["true_errors_body"]["accel_bias_g"], 5).tolist(),
        }
    except (UserError, OSError, ValueError) as exc:  # the summary must not fail on a damaged log
        return {"error": f"{type(exc).__name__}: {exc}"}


def summarize(
    sc: Scenario, rig_report: dict, log_path, wall_s, rc, cmd, logs, sd_log, cpu_s: float = 0.0
) -> dict:
    sim_s = _find(rig_report, "sim_seconds", "simulated_seconds", "sim_s", "time.sim_s")
    rig_wall = _find(rig_report, "wall_seconds", "wall_s", "time.wall_s")
    speed = _find(rig_report, "speed_ratio", "speed", "sim_per_wall")
    if speed is None and sim_s and rig_wall:
        speed = float(sim_s) / float(rig_wall) if rig_wall else None
    cpu_load = _find(rig_report, "cpu_load", "busy_fraction", "pins.busy.fraction", "pins.D6.fraction")
    return {
        "scenario": sc.name,
        "seed": sc.seed,
        "scenario_seconds": sc.seconds,
        "command": " ".join(cmd),
        "returncode": rc,
        "sim_seconds": sim_s,
        "wall_seconds_rig": rig_wall,
        "wall_seconds_total": round(wall_s, 3),
        "speed_sim_per_wall": speed
        if speed is not None
        else (float(sim_s) / wall_s if sim_s and wall_s else None),
        "rig_cpu_seconds": round(cpu_s, 3) if cpu_s > 0 else None,
        "speed_sim_per_cpu": (float(sim_s) / cpu_s) if sim_s and cpu_s > 0 else None,
        "cpu_load": cpu_load,
        "stages": _stage_stats(rig_report),
        "log": _log_figures(log_path),
        "log_path": log_path,
        "runs_in_stream": len(logs),
        "truth_check": _truth_check(log_path, sc, rig_report),
        "sd_log_path": sd_log,
        "faults": _find(rig_report, "faults", "faults_applied", default=[]),
        "crashed": _find(rig_report, "crashed", "firmware_crashed", "cpu_state"),
        "end_reason": _find(rig_report, "end_reason"),
        "resets": _find(rig_report, "resets"),
        "mpu": {
            k: _find(rig_report, f"mpu.{k}")
            for k in (
                "whoami",
                "samples",
                "measured_rate_hz",
                "fifo_overflows",
                "fifo_bytes_dropped",
                "saturated_accel",
                "saturated_gyro",
            )
        },
        "i2c": {
            name: {k: d.get(k) for k in ("part", "transactions", "nacks", "fault_nacks")}
            for name, d in (_find(rig_report, "i2c.devices", default={}) or {}).items()
            if isinstance(d, dict)
        },
        "sd": {
            k: _find(rig_report, f"sd.{k}")
            for k in ("present", "blocks_written", "write_errors", "stalls_applied")
        },
        "uart_tx_bytes": _find(rig_report, "uart.tx_bytes"),
        "stack_free_min_bytes": _find(rig_report, "stack_free_min_bytes", "stack.free_min_bytes"),
    }


def _fmt(v, unit=""):
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4g}{unit}"
    return f"{v}{unit}"


def format_report(s: dict) -> str:
    lines = [
        f"strapdown sim: scenario {s['scenario']} (seed {s['seed']}, {s['scenario_seconds']:g} s)",
        f"rig command: {s['command']}",
        f"rig exit code: {s['returncode']}" + ("" if s["returncode"] == 0 else "  (NOT 0)"),
        f"simulated: {_fmt(s['sim_seconds'], ' s')}   wall (rig): {_fmt(s['wall_seconds_rig'], ' s')}"
        f"   wall (total): {_fmt(s['wall_seconds_total'], ' s')}",
        f"speed: {_fmt(s['speed_sim_per_wall'])} simulated s per wall s "
        f"({_fmt(s.get('speed_sim_per_cpu'))} per CPU s of the rig process)",
        f"end: {_fmt(s.get('end_reason'))}   crashed: {_fmt(s.get('crashed'))}   "
        f"resets: {_fmt(s.get('resets'))}",
        f"CPU load (D6 busy fraction): {_fmt(s['cpu_load'])}",
        f"stack free (min): {_fmt(s['stack_free_min_bytes'], ' B')}",
        "",
        "per-stage marker pins (cycles at 16 MHz):",
    ]
    if s["stages"]:
        lines.append(f"  {'stage':<9} {'pulses':>8} {'mean':>9} {'max':>9} {'total':>13} {'fraction':>9}")
        for name, st in s["stages"].items():
            pulses = _find(st, "pulses", "count", "n")
            mean = _find(st, "mean_cycles", "mean", "mean_pulse_cycles")
            mx = _find(st, "max_cycles", "max", "max_pulse_cycles")
            tot = _find(st, "high_cycles", "total_cycles", "total_high_cycles")
            frac = _find(st, "fraction", "busy_fraction", "duty")
            lines.append(
                f"  {name:<9} {_fmt(pulses):>8} {_fmt(mean):>9} {_fmt(mx):>9} {_fmt(tot):>13} {_fmt(frac):>9}"
            )
    else:
        lines.append("  (the rig report has no marker-pin statistics)")
    mpu = s.get("mpu") or {}
    lines += [
        "",
        f"MPU-6050: {_fmt(mpu.get('samples'))} samples at {_fmt(mpu.get('measured_rate_hz'), ' Hz')}, "
        f"FIFO overflows {_fmt(mpu.get('fifo_overflows'))} ({_fmt(mpu.get('fifo_bytes_dropped'))} bytes "
        f"dropped), saturated accel/gyro samples {_fmt(mpu.get('saturated_accel'))}/"
        f"{_fmt(mpu.get('saturated_gyro'))}",
    ]
    for name, d in (s.get("i2c") or {}).items():
        lines.append(
            f"I2C {name} ({d.get('part')}): {_fmt(d.get('transactions'))} transactions, "
            f"{_fmt(d.get('nacks'))} NACKs ({_fmt(d.get('fault_nacks'))} injected)"
        )
    sd = s.get("sd") or {}
    if sd.get("present"):
        lines.append(
            f"SD: {_fmt(sd.get('blocks_written'))} blocks written, {_fmt(sd.get('write_errors'))} "
            f"write errors, {_fmt(sd.get('stalls_applied'))} stalls"
        )
    lines.append(f"UART TX: {_fmt(s.get('uart_tx_bytes'))} bytes")
    lg = s["log"]
    lines += [
        "",
        f"log: {s['log_path'] or 'none'}"
        + (f"  ({s['runs_in_stream']} runs in the serial stream)" if s["runs_in_stream"] > 1 else ""),
    ]
    for k, v in lg.items():
        lines.append(f"  {k}: {v}")
    lines.append(
        f"lost samples: {_fmt(lg.get('lost_samples'))}   sample-index gaps: "
        f"{_fmt(lg.get('index_gap_samples'))}"
    )
    tc = s.get("truth_check") or {}
    if tc.get("alignment"):
        al = tc["alignment"]
        lines += [
            "",
            f"truth alignment: sample 0 at {al['t_first_s']:.6f} s, period {al['period_s'] * 1e3:.6f} ms "
            f"({al['method']})",
        ]
        if al.get("warning"):
            lines.append(f"  WARNING: {al['warning']}")
        lines += [
            f"  gyro - truth (body, deg/s): mean {tc['gyro_minus_truth_mean_dps']} "
            f"(true bias {tc['true_gyro_bias_body_dps']}), std {tc['gyro_minus_truth_std_dps']}",
            f"  accel - truth (body, g): mean {tc['accel_minus_truth_mean_g']} "
            f"(true bias {tc['true_accel_bias_body_g']}), std {tc['accel_minus_truth_std_g']}",
        ]
    elif tc.get("error"):
        lines += ["", f"truth alignment: not possible ({tc['error']})"]
    if s["faults"]:
        lines.append(f"faults: {json.dumps(s['faults'])}")
    return "\n".join(lines) + "\n"

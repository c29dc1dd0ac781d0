"""strapdown card check PATH: is this SD card ready for the logger?

PATH is a card image, a block device (/dev/sdX, /dev/mmcblk0; needs read permission) or
the directory where the card is mounted. Reported: file system (FAT32, FAT16/FAT12, exFAT,
NTFS, other), cluster size, capacity and free space, the largest contiguous free run (each
run preallocates up to 256 MiB in one piece, at least 1 MiB), and the LOGnnnnn.BIN files
already on it, then what to do, as OpenLog-style loggers advise.

On an image or a device the verdict is the firmware's own: the core's FAT32 mount
(firmware/lib/strapdown/sd_fat32, through the host's core library) reads the card's boot
sectors as the logger will. A mounted directory gives only what the operating system
reports (type, cluster size, free space, files); pass the device for the full check.

What the firmware accepts: FAT32 with 512-byte sectors (MBR with a FAT32 partition, or a
superfloppy). Recommended: an SDHC card of 4-32 GB, FAT32, 32 KiB clusters (README.md
"SD card").
"""

from __future__ import annotations

import ctypes
import os
import re
import struct

import numpy as np

from .. import core
from ..errors import UserError
from ._common import write_json

NAME = "card"
HELP = "check an SD card (mounted directory, block device or image) for the logger"
DESCRIPTION = __doc__

SECTOR = 512
LOG_NAME = re.compile(r"^LOG(\d{5})\.BIN$", re.I)
# the firmware's preallocation (docs/firmware.md "SD backend"): 256 MiB, halved down to 1 MiB
PREALLOC_WANT_BYTES = 256 << 20
PREALLOC_MIN_BYTES = 1 << 20
RECOMMENDED_CLUSTER_BYTES = 32 << 10
SMALL_CLUSTER_BYTES = (
    512 << 4
)  # the firmware refuses smaller clusters (SD_FAT32_MIN_CLUSTER_LOG2, sd_fat32.h)
SDHC_MIN_BYTES = 2 << 30  # SD Association: SDSC <= 2 GB, SDHC 2-32 GB, SDXC > 32 GB
SDHC_MAX_BYTES = 32 << 30
# sd_fat32_status_t (firmware/lib/strapdown/sd_fat32.h)
MOUNT_ERRORS = {
    -1: "read failed",
    -3: "no 0x55AA boot signature",
    -4: "MBR without any partition",
    -5: "not FAT32 (NTFS or another file system)",
    -12: "FAT12/FAT16 (the SD formatter's choice on cards of 2 GB and less): format FAT32",
    -13: "exFAT (the SD formatter's choice on cards of 64 GB and more): format FAT32",
    -14: "FAT32 with clusters below 8 KiB: format with 32 KiB clusters",
    -6: "FAT32 with a geometry the logger does not support (sector size not 512 B, "
    "cluster size not a power of two, or broken totals)",
}


def add_arguments(p):
    sub = p.add_subparsers(dest="card_action", metavar="ACTION", required=True)
    c = sub.add_parser("check", help="file system, cluster size, free space, logs on the card; advice")
    c.add_argument("path", metavar="PATH", help="mount directory, block device or card image")
    c.add_argument("--json", action="store_true", help="the findings as JSON")


# ---- reading a raw card (image or device)
class Raw:
    def __init__(self, path):
        try:
            self.fh = open(path, "rb")
        except OSError as exc:
            hint = (
                " (read access to the device: run as root, or add yourself to the 'disk' group)"
                if path.startswith("/dev/")
                else ""
            )
            raise UserError(f"{path}: cannot open: {exc.strerror}{hint}") from exc
        self.fh.seek(0, os.SEEK_END)
        self.size = self.fh.tell()

    def read(self, lba, n=1):
        self.fh.seek(lba * SECTOR)
        return self.fh.read(n * SECTOR)

    def close(self):
        self.fh.close()


def _volume_start(raw):
    """(first sector of the volume, partition type or None) from sector 0."""
    s0 = raw.read(0)
    if len(s0) < SECTOR or s0[510:512] != b"\x55\xaa":
        return 0, None
    if (
        s0[3:11] in (b"EXFAT   ", b"NTFS    ")
        or s0[0] in (0xEB, 0xE9)
        and struct.unpack_from("<H", s0, 11)[0] in (512, 1024, 2048, 4096)
    ):
        return 0, None  # a boot sector at 0: superfloppy
    for i in range(4):
        e = s0[446 + 16 * i : 462 + 16 * i]
        ptype, lba = e[4], struct.unpack_from("<I", e, 8)[0]
        if ptype:
            return lba, ptype
    return 0, None


def inspect_raw(raw):
    """Facts from the volume's boot sector and (FAT) its FAT and root directory."""
    start, ptype = _volume_start(raw)
    bs = raw.read(start)
    info = {"source": "raw", "capacity_bytes": raw.size, "partition_type": ptype}
    if len(bs) < SECTOR or bs[510:512] != b"\x55\xaa":
        info["fs"] = "unknown"
        return info
    if bs[3:11] == b"EXFAT   ":
        info["fs"] = "exFAT"
        info["cluster_bytes"] = (1 << bs[108]) * (1 << bs[109])
        info["volume_bytes"] = struct.unpack_from("<Q", bs, 72)[0] * (1 << bs[108])
        return info
    if bs[3:11] == b"NTFS    ":
        info["fs"] = "NTFS"
        return info
    bps, spc, rsvd, nfats, root_ent, tot16, fatsz16, tot32, fatsz32, root_clus = (
        struct.unpack_from("<H", bs, 11)[0],
        bs[13],
        struct.unpack_from("<H", bs, 14)[0],
        bs[16],
        struct.unpack_from("<H", bs, 17)[0],
        struct.unpack_from("<H", bs, 19)[0],
        struct.unpack_from("<H", bs, 22)[0],
        struct.unpack_from("<I", bs, 32)[0],
        struct.unpack_from("<I", bs, 36)[0],
        struct.unpack_from("<I", bs, 44)[0],
    )
    if not bps or not spc or not nfats:
        info["fs"] = "unknown"
        return info
    fatsz = fatsz16 or fatsz32
    total = tot16 or tot32
    root_secs = (root_ent * 32 + bps - 1) // bps
    data_lba = start + rsvd + nfats * fatsz + root_secs
    clusters = (total - (data_lba - start)) // spc
    fat32 = fatsz16 == 0 and root_ent == 0  # fatgen103, as sd_fat32 and Linux decide
    info.update(
        fs="FAT32" if fat32 else ("FAT16" if clusters >= 4085 else "FAT12"),
        cluster_bytes=bps * spc,
        volume_bytes=total * bps,
        clusters=clusters,
        sector_bytes=bps,
    )
    if bps != SECTOR:
        return info
    fat_lba = start + rsvd
    if fat32:
        fat = np.frombuffer(raw.read(fat_lba, fatsz)[: (clusters + 2) * 4], dtype="<u4") & 0x0FFFFFFF
    else:
        fat = np.frombuffer(raw.read(fat_lba, fatsz)[: (clusters + 2) * 2], dtype="<u2").astype(np.uint32)
    free = fat[2 : clusters + 2] == 0
    info["free_bytes"] = int(free.sum()) * bps * spc
    info["largest_free_run_bytes"] = _longest_run(free) * bps * spc
    # root directory: FAT32 follows its chain, FAT12/16 have a fixed area
    if fat32:
        entries, c, seen = b"", root_clus, set()
        while 2 <= c < clusters + 2 and c not in seen and len(seen) < 4096:
            seen.add(c)
            entries += raw.read(data_lba + (c - 2) * spc, spc)
            c = int(fat[c]) if c < len(fat) else 0x0FFFFFFF
    else:
        entries = raw.read(start + rsvd + nfats * fatsz, root_secs)
    info["logs"] = _logs_in_dir(entries)
    return info


def _longest_run(mask):
    if not mask.any():
        return 0
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return int((ends - starts).max())


def _logs_in_dir(entries):
    logs = []
    for off in range(0, len(entries) - 31, 32):
        e = entries[off : off + 32]
        if e[0] == 0:
            break
        if e[0] == 0xE5 or e[11] == 0x0F or e[11] & 0x18:
            continue
        name = e[0:8].decode("latin-1").rstrip() + "." + e[8:11].decode("latin-1").rstrip()
        if LOG_NAME.match(name):
            logs.append({"name": name.upper(), "bytes": struct.unpack_from("<I", e, 28)[0]})
    return sorted(logs, key=lambda x: x["name"])


def firmware_mount(raw):
    """The firmware's own check of this card (strapdown.core.card_check: sd_fat32_mount and
    sd_fat32_suits): 0 (the logger accepts it) or a negative sd_fat32_status_t; None when
    the core library is not available."""
    try:
        return core.card_check(raw.read)
    except UserError:
        return None


# ---- a mounted card
def _mount_type(path):
    """(fs type, device) of the mount holding path, from /proc/mounts (Linux)."""
    real = os.path.realpath(path)
    best = ("", "", "")
    try:
        with open("/proc/mounts") as fh:
            for ln in fh:
                dev, mnt, typ = ln.split()[:3]
                mnt = mnt.replace("\\040", " ")
                if (real == mnt or real.startswith(mnt.rstrip("/") + "/")) and len(mnt) > len(best[1]):
                    best = (dev, mnt, typ)
    except OSError:
        pass
    return best[2], best[0]


def inspect_mounted(path):
    info = {"source": "mounted"}
    if hasattr(os, "statvfs"):
        st = os.statvfs(path)
        info.update(
            cluster_bytes=st.f_bsize,
            volume_bytes=st.f_blocks * st.f_frsize,
            free_bytes=st.f_bavail * st.f_frsize,
        )
        info["clusters"] = st.f_blocks * st.f_frsize // st.f_bsize if st.f_bsize else 0
    else:  # Windows
        free, total = ctypes.c_ulonglong(), ctypes.c_ulonglong()
        spc, bps, nfree, nclus = (ctypes.c_ulong() for _ in range(4))
        root = os.path.splitdrive(os.path.abspath(path))[0] + "\\"
        k32 = ctypes.windll.kernel32  # type: ignore[attr-defined]
        k32.GetDiskFreeSpaceW(
            root, ctypes.byref(spc), ctypes.byref(bps), ctypes.byref(nfree), ctypes.byref(nclus)
        )
        k32.GetDiskFreeSpaceExW(root, ctypes.byref(free), ctypes.byref(total), None)
        info.update(
            cluster_bytes=spc.value * bps.value,
            volume_bytes=total.value,
            free_bytes=free.value,
            clusters=nclus.value,
        )
        name = ctypes.create_unicode_buffer(64)
        k32.GetVolumeInformationW(root, None, 0, None, None, None, name, 64)
        info["os_fs"] = name.value
    typ, dev = _mount_type(path)
    if typ:
        info["os_fs"], info["device"] = typ, dev
    t = info.get("os_fs", "").lower()
    if t in ("vfat", "msdos", "fat", "fat32", "fat16"):
        # FAT32 or FAT16 is decided by the cluster count (fatgen103: >= 65525 is FAT32)
        info["fs"] = (
            "FAT32"
            if t == "fat32" or info.get("clusters", 0) >= 65525
            else ("FAT16" if t == "fat16" else "FAT32 or FAT16")
        )
    elif t == "exfat":
        info["fs"] = "exFAT"
    elif t in ("ntfs", "ntfs3", "fuseblk"):
        info["fs"] = "NTFS" if t != "fuseblk" else "unknown (fuse)"
    else:
        info["fs"] = t or "unknown"
    info["logs"] = sorted(
        (
            {"name": f.upper(), "bytes": os.path.getsize(os.path.join(path, f))}
            for f in os.listdir(path)
            if LOG_NAME.match(f)
        ),
        key=lambda x: x["name"],
    )
    return info


# ---- verdict and advice
def advice(info):
    """(ok, list of problems, list of advice lines)."""
    problems, tips = [], []
    fs = info.get("fs", "unknown")
    m = info.get("firmware_mount")
    if m is not None and m != 0:
        problems.append(f"the logger cannot use this card: {MOUNT_ERRORS.get(m, f'mount error {m}')}")
    if fs == "exFAT":
        problems.append(
            "exFAT (cards of 64 GB and more come formatted so; the SD Association's formatter "
            "also makes exFAT there): the logger needs FAT32"
        )
        tips.append(
            "use a 4-32 GB SDHC card, or format this one FAT32 with a tool that allows it on big "
            'cards (README.md "SD card"); the logger never uses more than the first 4 GiB of a file'
        )
    elif fs in ("FAT16", "FAT12"):
        problems.append(
            f"{fs} (cards of 2 GB and less, and the SD Association's formatter there): the logger "
            "needs FAT32"
        )
        tips.append(
            "format it FAT32 (`mkfs.vfat -F 32 -s 64`, Windows `format X: /FS:FAT32 /A:32K`, macOS "
            "`diskutil eraseDisk FAT32 LOGGER MBRFormat diskN`), or better use a 4-32 GB SDHC card"
        )
    elif fs == "NTFS" or (fs not in ("FAT32", "FAT32 or FAT16") and m is None):
        problems.append(f"file system {fs}: the logger needs FAT32")
        tips.append('format the card FAT32 with 32 KiB clusters (README.md "SD card")')
    cb = info.get("cluster_bytes")
    if fs.startswith("FAT32") and cb:
        if cb < SMALL_CLUSTER_BYTES:
            problems.append(
                f"clusters of {cb} B: the logger refuses them (every run start would write a FAT "
                f"chain of {PREALLOC_WANT_BYTES // cb} entries: seconds before the file is safe)"
            )
            tips.append("reformat with 32 KiB clusters (mkfs.vfat -F 32 -s 64; Windows /A:32K)")
        elif cb != RECOMMENDED_CLUSTER_BYTES:
            tips.append(f"clusters of {cb // 1024} KiB work; 32 KiB is the recommended size")
    vol = info.get("volume_bytes") or info.get("capacity_bytes")
    if vol and vol < SDHC_MIN_BYTES:
        tips.append(
            "a card of 2 GB or less is SDSC: slower and formatted FAT16 by most tools; 4-32 GB SDHC is "
            "recommended"
        )
    elif vol and vol > SDHC_MAX_BYTES and fs.startswith("FAT32"):
        tips.append("a card over 32 GB is SDXC: it works as FAT32, but Windows' own format offers only exFAT")
    run = info.get("largest_free_run_bytes")
    free = info.get("free_bytes")
    if run is not None and run < PREALLOC_MIN_BYTES:
        problems.append("no contiguous free 1 MiB: the logger cannot create a file (card full)")
        tips.append("copy the logs off and delete them (or reformat)")
    elif run is not None and run < PREALLOC_WANT_BYTES:
        tips.append(
            f"the largest contiguous free space is {run / 2**20:.0f} MiB: runs are limited to that "
            "(a full run preallocates 256 MiB: 5.8 h at 250 Hz, 12.8 kB/s); free space or reformat"
        )
    elif free is not None and free < PREALLOC_WANT_BYTES:
        tips.append(f"{free / 2**20:.0f} MiB free: less than one full run (256 MiB)")
    logs = info.get("logs") or []
    if len(logs) >= 500:
        tips.append(
            f"{len(logs)} log files in the root directory: copy them off and delete them (the root "
            "directory is not extended; 1024 entries with 32 KiB clusters)"
        )
    if logs and logs[-1]["name"] == "LOG99999.BIN":
        problems.append("LOG99999.BIN exists: no next file number")
    if info.get("source") == "mounted" and m is None:
        tips.append(
            "a mounted card is checked from what the OS reports; for the logger's own mount check "
            f"pass the device{' ' + info['device'] if info.get('device', '').startswith('/dev/') else ''}"
            " (read access needed)"
        )
    return not problems, problems, tips


def check(path):
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file, device or directory")
    if os.path.isdir(path):
        info = inspect_mounted(path)
        dev = info.get("device", "")
        if dev.startswith("/dev/") and info["fs"].startswith(("FAT", "exFAT")):
            try:
                raw = Raw(dev)  # the full check where the device is readable
            except UserError:
                raw = None
            if raw is not None:
                try:
                    info["firmware_mount"] = firmware_mount(raw)
                    extra = inspect_raw(raw)
                finally:
                    raw.close()
                for k in ("fs", "largest_free_run_bytes", "cluster_bytes"):
                    if k in extra:
                        info[k] = extra[k]
    else:
        raw = Raw(path)
        try:
            info = inspect_raw(raw)
            info["firmware_mount"] = firmware_mount(raw)
        finally:
            raw.close()
    info["path"] = path
    ok, problems, tips = advice(info)
    info.update(ok=ok, problems=problems, advice=tips)
    return info


def _mib(b):
    return f"{b / 2**20:,.0f} MiB" if b < 10 * 2**30 else f"{b / 2**30:,.1f} GiB"


def run(args) -> int:
    info = check(args.path)
    if args.json:
        write_json(info)
        return 0 if info["ok"] else 1
    print(f"card            {info['path']} ({'mounted' if info['source'] == 'mounted' else 'raw sectors'})")
    print(
        f"file system     {info.get('fs', 'unknown')}"
        + (f" (OS: {info['os_fs']})" if info.get("os_fs") else "")
    )
    m = info.get("firmware_mount")
    if m is not None:
        print(f"logger's mount  {'OK' if m == 0 else 'FAILS: ' + MOUNT_ERRORS.get(m, str(m))}")
    if info.get("cluster_bytes"):
        print(
            f"cluster size    {info['cluster_bytes'] // 1024 if info['cluster_bytes'] >= 1024 else info['cluster_bytes']}"
            f" {'KiB' if info['cluster_bytes'] >= 1024 else 'B'}"
        )
    if info.get("volume_bytes"):
        print(f"size            {_mib(info['volume_bytes'])}")
    if info.get("free_bytes") is not None:
        print(
            f"free            {_mib(info['free_bytes'])}"
            + (
                f", largest contiguous {_mib(info['largest_free_run_bytes'])}"
                if info.get("largest_free_run_bytes") is not None
                else ""
            )
        )
    logs = info.get("logs") or []
    if logs:
        tot = sum(x["bytes"] for x in logs)
        print(f"logs            {len(logs)} ({logs[0]['name']} .. {logs[-1]['name']}, {_mib(tot)})")
    else:
        print("logs            none")
    for p in info["problems"]:
        print(f"PROBLEM         {p}")
    for t in info["advice"]:
        print(f"advice          {t}")
    print("verdict         " + ("ready for the logger" if info["ok"] else "NOT usable as it is"))
    return 0 if info["ok"] else 1

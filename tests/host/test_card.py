"""strapdown card check on card images made by the independent tools (mkfs.vfat, mtools):
the verdict on an image is the core's own FAT32 mount (the firmware's), the rest (type,
clusters, free space, logs) is read from the volume."""

import json
import shutil
import subprocess

import pytest

from strapdown import cli

pytestmark = pytest.mark.skipif(
    not shutil.which("mkfs.vfat") or not shutil.which("mcopy"), reason="needs dosfstools and mtools"
)


def _mkfs(path, size_mb, *opts):
    with open(path, "wb") as f:
        f.truncate(size_mb << 20)
    subprocess.run(["mkfs.vfat", *opts, str(path)], check=True, capture_output=True)
    return path


def _check(path, capsys):
    rc = cli.main(["card", "check", str(path), "--json"])
    return rc, json.loads(capsys.readouterr().out)


def test_a_users_fat32_card_with_logs_is_ready(tmp_path, capsys):
    from strapdown.sim.runner import make_sd_image

    img = make_sd_image(tmp_path / "card.img")  # 2.5 GiB sparse, FAT32, 32 KiB clusters
    for n in (1, 2):
        src = tmp_path / f"LOG0000{n}.BIN"
        src.write_bytes(b"\0" * (1024 * n))
        subprocess.run(["mcopy", "-i", str(img), str(src), f"::LOG0000{n}.BIN"], check=True)
    rc, info = _check(img, capsys)
    assert rc == 0 and info["ok"] and info["firmware_mount"] == 0
    assert info["fs"] == "FAT32" and info["cluster_bytes"] == 32768
    assert [x["name"] for x in info["logs"]] == ["LOG00001.BIN", "LOG00002.BIN"]
    assert [x["bytes"] for x in info["logs"]] == [1024, 2048]
    assert info["largest_free_run_bytes"] >= 256 << 20 and info["problems"] == []


def test_fat16_is_refused_with_the_logger_s_own_mount(tmp_path, capsys):
    img = _mkfs(tmp_path / "fat16.img", 64, "-F", "16")
    rc, info = _check(img, capsys)
    assert rc == 1 and info["fs"] == "FAT16" and info["firmware_mount"] == -12
    assert any("needs FAT32" in p for p in info["problems"])
    assert any("mkfs.vfat -F 32" in t for t in info["advice"])


def test_exfat_boot_sector_is_named(tmp_path, capsys):
    img = tmp_path / "exfat.img"
    bs = bytearray(512)
    bs[0:3] = b"\xeb\x76\x90"
    bs[3:11] = b"EXFAT   "
    bs[72:80] = (64 << 20 >> 9).to_bytes(8, "little")
    bs[108], bs[109] = 9, 6  # 512 B sectors, 32 KiB clusters
    bs[510:512] = b"\x55\xaa"
    img.write_bytes(bytes(bs) + b"\0" * (1 << 20))
    rc, info = _check(img, capsys)
    assert rc == 1 and info["fs"] == "exFAT" and info["firmware_mount"] == -13
    assert any("exFAT" in p for p in info["problems"])


def test_tiny_clusters_and_a_full_card_are_problems(tmp_path, capsys):
    img = _mkfs(tmp_path / "small.img", 80, "-F", "32", "-s", "1")
    rc, info = _check(img, capsys)
    assert rc == 1 and info["firmware_mount"] == -14 and info["cluster_bytes"] == 512
    assert any("clusters of 512 B" in p for p in info["problems"])
    full = tmp_path / "fill.bin"
    full.write_bytes(b"\1" * (info["free_bytes"] - 512 * 1024))
    subprocess.run(["mcopy", "-i", str(img), str(full), "::FILL.DAT"], check=True)
    rc, info = _check(img, capsys)
    assert info["largest_free_run_bytes"] < 1 << 20
    assert any("no contiguous free 1 MiB" in p for p in info["problems"])


def test_mounted_directory_and_bad_paths(tmp_path, capsys):
    d = tmp_path / "mnt"
    d.mkdir()
    (d / "LOG00007.BIN").write_bytes(b"x" * 10)
    (d / "notes.txt").write_text("x")
    rc, info = _check(d, capsys)
    assert info["source"] == "mounted" and [x["name"] for x in info["logs"]] == ["LOG00007.BIN"]
    assert info["fs"] not in ("FAT32",) and not info["ok"]  # tmp is no FAT volume
    assert cli.main(["card", "check", str(tmp_path / "nope")]) == 1
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.img"
    junk.write_bytes(b"\0" * 4096)
    rc, info = _check(junk, capsys)
    assert rc == 1 and info["fs"] == "unknown" and info["firmware_mount"] == -3

"""platformio.ini (what users build) and firmware/firmware.mk (the offline build that CI and
the rig use) must give the UNO images the same options: the sizes in docs/budgets.md are
measured with firmware.mk, and the SD image fits only with them."""
import configparser
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _mk_var(name):
    text = (ROOT / "firmware" / "firmware.mk").read_text().replace("\\\n", " ")
    m = re.search(rf"^{name}\s*:?=(.*)$", text, re.M)
    assert m, f"{name} not in firmware.mk"
    return m.group(1).split()


def _ini():
    cp = configparser.ConfigParser(interpolation=None)
    cp.read(ROOT / "platformio.ini")
    return cp


def _flags(cp, env):
    """build_flags of an env with ${section.option} references expanded."""
    raw = cp[env].get("build_flags", "")
    def sub(m):
        sec, opt = m.group(1), m.group(2)
        return cp[sec][opt]
    return re.sub(r"\$\{([^.}]+)\.([^}]+)\}", sub, raw).split()


def test_size_options_match_the_offline_build():
    cp = _ini()
    size = set(_mk_var("FW_SIZE_OPT"))
    targets = {"-mcall-prologues", "-mrelax", "-mstrict-X", "-fno-jump-tables"}
    assert targets <= set(_mk_var("FW_OPT"))
    for env in ("env:uno", "env:uno_serial", "env:uno_qf"):
        flags = set(_flags(cp, env))
        assert size <= flags, (env, size - flags)
        assert targets <= flags, (env, targets - flags)
        assert "-Wl,--relax" in flags, env          # -mrelax alone does not reach ld
        # LTO stays on (PlatformIO's default), as in firmware.mk
        assert "-flto" not in cp[env].get("build_unflags", "") + cp["uno_common"].get("build_unflags", "")
    assert "-flto" in _mk_var("FW_LTO")
    assert set(_mk_var("FW_GLUE_OPT")) <= set(cp["uno_common"]["build_src_flags"].split())


def test_sd_and_quaternion_switches_match():
    cp = _ini()
    sdfat_cfg = set(_mk_var("FW_SDFAT_CFG"))
    uno = set(_flags(cp, "env:uno"))
    assert "-DSD_BACKEND_SDFAT=1" in uno and sdfat_cfg <= uno
    assert "greiman/SdFat" in cp["env:uno"]["lib_deps"]
    assert "-DSD_BACKEND_SDFAT=0" in set(_flags(cp, "env:uno_serial"))
    qf_off = _mk_var("FW_QF_CORE")
    assert set(qf_off) <= uno and set(qf_off) <= set(_flags(cp, "env:uno_serial"))
    assert not set(qf_off) & set(_flags(cp, "env:uno_qf"))
    # the full CRC table only where firmware.mk puts it (the serial image; not SD, not qf)
    crc = _mk_var("FW_CRC_DEFS")
    assert crc == ["-DSD_CRC_TABLE256=1"]
    assert set(crc) <= set(_flags(cp, "env:uno_serial"))
    assert not set(crc) & (uno | set(_flags(cp, "env:uno_qf")))

"""One AVR build configuration: firmware/avr.mk (the offline build that CI and the rig use)
and platformio.ini (what users build) must give the UNO images the same options: the sizes
in docs/budgets.md are measured with the offline build, and the SD image fits only with
them. Every flag on either side is accounted for: the same in both, a PlatformIO default
that avr.mk states explicitly, or an offline-only option listed below with its reason.
Every makefile that compiles for the AVR takes its options from avr.mk."""

import configparser
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
AVR_MK = ROOT / "firmware" / "avr.mk"
FIRMWARE_MK = ROOT / "firmware" / "firmware.mk"
AVR_MAKEFILES = [
    FIRMWARE_MK,
    ROOT / "firmware" / "bench" / "bench.mk",
    ROOT / "firmware" / "bench" / "qf" / "qf.mk",
    ROOT / "rig" / "rig.mk",
]

# What PlatformIO's atmelavr/arduino build adds by itself for board = uno (its builder's
# CCFLAGS/CXXFLAGS/CPPDEFINES); avr.mk states them because make has no such defaults.
PIO_DEFAULTS = {
    "-Os",
    "-ffunction-sections",
    "-fdata-sections",
    "-flto",
    "-std=gnu11",
    "-std=gnu++11",
    "-fno-exceptions",
    "-fno-threadsafe-statics",
}
# Offline-only options, none of which changes the code of an image:
OFFLINE_ONLY = {
    "-g": "debug information for the rig's profiler (not in the image)",
    "-fno-fat-lto-objects": "object file format (LTO bytecode only), same code",
    "-fno-rtti": "no code of the project uses RTTI",
}


def _mk_vars(overrides=None):
    """Simple-assignment variables of avr.mk + firmware.mk, $(VAR) references expanded;
    overrides as given on a make command line."""
    vals = {"ROOT": str(ROOT), "BUILD": str(ROOT / "build")}  # what the top Makefile sets
    vals.update(overrides or {})
    for path in (AVR_MK, FIRMWARE_MK):
        text = path.read_text().replace("\\\n", " ")
        for m in re.finditer(r"^([A-Z0-9_]+)\s*(?::|\?)?=(.*)$", text, re.M):
            vals.setdefault(m.group(1), m.group(2).split("#")[0].strip())

    def expand(value, depth=0):
        assert depth < 20, value
        return re.sub(r"\$\(([A-Z0-9_]+)\)", lambda m: expand(vals.get(m.group(1), ""), depth + 1), value)

    return {k: expand(v) for k, v in vals.items()}


def _mk(name, overrides=None):
    v = _mk_vars(overrides)
    assert name in v, f"{name} not in avr.mk / firmware.mk"
    return v[name].split()


def _ini():
    cp = configparser.ConfigParser(interpolation=None)
    cp.read(ROOT / "platformio.ini")
    return cp


def _expand_ini(cp, raw):
    return re.sub(r"\$\{([^.}]+)\.([^}]+)\}", lambda m: cp[m.group(1)][m.group(2)], raw)


def _flags(cp, env):
    """build_flags of an env with ${section.option} references expanded."""
    return _expand_ini(cp, cp[env].get("build_flags", "")).split()


def _qf_overrides():
    """The variables `make firmware-qf` sets on its sub-make (firmware.mk)."""
    text = FIRMWARE_MK.read_text().replace("\\\n", " ")
    m = re.search(r"^firmware-qf:\s*\n\t.*\$\(MAKE\).*? firmware (.*)$", text, re.M)
    assert m, "firmware-qf recipe not found in firmware.mk"
    return dict(a.split("=", 1) for a in m.group(1).split() if "=" in a and not a.startswith("FW_OUT="))


# image -> (PlatformIO env, the offline build's image switches, make overrides)
IMAGES = {
    "sd": ("env:uno", "FW_SD_DEFS", {}),
    "serial": ("env:uno_serial", "FW_SERIAL_DEFS", {}),
    "qf": ("env:uno_qf", "FW_SERIAL_DEFS", _qf_overrides()),
}


def _offline_flags(image):
    """Every compile flag the offline build gives the core and glue of an image (-I paths
    and the Arduino core's defines aside), plus the link's relaxation."""
    _env, switches, over = IMAGES[image]
    flags = set(_mk("AVR_CXXFLAGS")) | set(_mk("AVR_WARN"))
    flags |= {f for f in _mk(switches, over) if not f.startswith("-I")}
    flags |= set(_mk("FW_QF_CORE", over))
    flags -= set(_mk("AVR_MCU"))  # board_build.mcu / f_cpu, checked below
    assert "-mrelax" in _mk("AVR_LDFLAGS")  # what makes the driver pass --relax to ld
    flags.add("-Wl,--relax")  # PlatformIO's way to say the same
    return flags


def test_every_flag_of_every_image_matches():
    cp = _ini()
    assert _qf_overrides() == {"FW_QF_CORE": "", "FW_CRC_DEFS": ""}
    for image, (env, _, _) in IMAGES.items():
        ours = _offline_flags(image)
        theirs = set(_flags(cp, env))
        missing_in_pio = ours - theirs - PIO_DEFAULTS - set(OFFLINE_ONLY)
        missing_offline = theirs - ours
        assert not missing_in_pio, (image, env, "in avr.mk/firmware.mk only", missing_in_pio)
        assert not missing_offline, (image, env, "in platformio.ini only", missing_offline)
        # LTO stays on in PlatformIO (its default), as in avr.mk
        assert "-flto" not in cp[env].get("build_unflags", "") + cp["uno_common"].get("build_unflags", "")


def test_pio_defaults_and_offline_only_options_are_really_in_avr_mk():
    # the lists above must not excuse options that avr.mk no longer has (a dead exception)
    offline = set(_mk("AVR_CFLAGS")) | set(_mk("AVR_CXXFLAGS"))
    assert PIO_DEFAULTS <= offline, PIO_DEFAULTS - offline
    assert set(OFFLINE_ONLY) <= offline, set(OFFLINE_ONLY) - offline


def test_glue_and_warnings_match():
    cp = _ini()
    assert _mk("AVR_GLUE_OPT") == cp["uno_common"]["build_src_flags"].split()
    assert _mk("AVR_WARN") == cp["uno_common"]["warn_flags"].split()
    for env in ("env:uno", "env:uno_serial", "env:uno_qf"):
        flags = _flags(cp, env)
        assert [f for f in flags if f.startswith("-W") and not f.startswith("-Wl,")] == _mk("AVR_WARN"), env


def test_board_matches():
    cp = _ini()
    common = cp["uno_common"]
    assert common["board"] == "uno" and common["framework"] == "arduino"
    assert common["board_build.mcu"] == _mk("AVR_MCU_NAME")[0]
    assert common["board_build.f_cpu"] == _mk("AVR_F_CPU")[0]
    assert _mk("AVR_MCU") == [f"-mmcu={_mk('AVR_MCU_NAME')[0]}", f"-DF_CPU={_mk('AVR_F_CPU')[0]}"]


def test_library_versions_match():
    """Every lib_deps entry of platformio.ini has its version spec in avr.mk
    (AVR_<NAME>_VERSION), and the git-ignored copy the offline build uses, where present,
    is a version that spec accepts."""
    cp = _ini()
    deps = []
    # env:native's googletest is the host test framework, not part of an AVR image
    for sec in (s for s in cp.sections() if s != "env:native"):
        for line in _expand_ini(cp, cp[sec].get("lib_deps", "")).splitlines():
            if line.strip():
                m = re.match(r"^\s*([\w.-]+)/([\w.-]+)\s*@\s*(\S+)\s*$", line)
                assert m, f"lib_deps entry without a version: {line!r}"
                deps.append(m.groups())
    assert deps, "no lib_deps in platformio.ini"
    for _owner, name, spec in deps:
        assert _mk(f"AVR_{name.upper()}_VERSION") == [spec], name
    props = Path(_mk("AVR_SDFAT_ROOT")[0]) / "library.properties"
    if props.is_file():
        version = re.search(r"^version=(\S+)", props.read_text(), re.M).group(1)
        spec = _mk("AVR_SDFAT_VERSION")[0]
        if spec.startswith("~"):
            want = spec[1:].split(".")
            assert version.split(".")[:2] == want[:2] and tuple(map(int, version.split("."))) >= tuple(
                map(int, want)
            ), (version, spec)
        else:  # an exact pin
            assert version == spec, (version, spec)


def test_sd_and_quaternion_switches_match():
    cp = _ini()
    uno = set(_flags(cp, "env:uno"))
    serial = set(_flags(cp, "env:uno_serial"))
    qf = set(_flags(cp, "env:uno_qf"))
    assert "-DSD_BACKEND_SDFAT=1" in uno and set(_mk("AVR_SDFAT_DEFS")) <= uno
    assert "-DSD_BACKEND_SDFAT=0" in serial and "-DSD_BACKEND_SDFAT=0" in qf
    qf_off = _mk("FW_QF_CORE")
    assert set(qf_off) <= uno and set(qf_off) <= serial and not set(qf_off) & qf
    # the full CRC table only where firmware.mk puts it (the serial image; not SD, not qf)
    crc = _mk("FW_CRC_DEFS")
    assert crc == ["-DSD_CRC_TABLE256=1"]
    assert set(crc) <= serial and not set(crc) & (uno | qf)


def test_every_avr_makefile_uses_avr_mk():
    for mk in AVR_MAKEFILES:
        text = mk.read_text()
        assert re.search(r"^include .*avr\.mk\s*$", text, re.M), f"{mk.name} does not include avr.mk"
        body = "\n".join(l.split("#")[0] for l in text.splitlines())
        # tools, MCU and clock only through avr.mk's variables (AVR_TOOLCHAIN reaches them all)
        for word in (
            "avr-gcc",
            "avr-g++",
            "avr-size",
            "avr-nm",
            "avr-objcopy",
            "-mmcu",
            "F_CPU",
            "/usr/share/arduino",
            ".pio/libdeps",
        ):
            assert word not in body, f"{mk.name} names {word} itself (use firmware/avr.mk)"


def test_toolchain_prefix_reaches_every_tool():
    text = AVR_MK.read_text()
    assert re.search(r"^AVR_TOOLCHAIN\s*\?=\s*$", text, re.M)
    for tool in ("AVR_CC", "AVR_CXX", "AVR_AR", "AVR_SIZE", "AVR_OBJCOPY", "AVR_NM"):
        m = re.search(rf"^{tool}\s*:=\s*(\S+)", text, re.M)
        assert m and m.group(1).startswith("$(AVR_BIN)"), tool

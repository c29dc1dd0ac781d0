"""Build of the host package's native part: the portable core compiled into the wheel.

The core's C++11 sources (firmware/lib/strapdown/*.cpp of the checkout, or the copy an
sdist carries in _core_src/) become one plain shared library, strapdown/_strapdown_core.*,
loaded by strapdown.core through ctypes: no Python C-API, so one wheel per platform
(py3-none-<platform>) serves every Python version. Why setuptools and ctypes: docs/host.md
"Packaging". Metadata lives in pyproject.toml; this file only adds the build steps.
"""

import glob
import os
import re
import shutil
import sys

from setuptools import Extension, setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_ext import build_ext
from setuptools.command.sdist import sdist

HERE = os.path.dirname(os.path.abspath(__file__))
CHECKOUT_CORE = os.path.normpath(os.path.join(HERE, "..", "firmware", "lib", "strapdown"))
BUNDLED_CORE = os.path.join(HERE, "_core_src")  # filled at sdist time, git-ignored
LIB_NAME = "_strapdown_core"  # strapdown.core.LIB_NAME
# MSVC has no __attribute__ and hides M_PI; the core keeps GCC attributes for the AVR.
MSVC_COMPAT = "#pragma once\n#define __attribute__(x)\n"
UNIX_FLAGS = ["-std=c++11", "-O2", "-fno-exceptions", "-fno-rtti", "-ffp-contract=off"]
MSVC_FLAGS = ["/std:c++14", "/O2", "/EHs-c-", "/utf-8", "/D_USE_MATH_DEFINES", "/D_CRT_SECURE_NO_WARNINGS"]


def core_dir() -> str:
    """The checkout's core when present, else the sdist's bundled copy."""
    for d in (CHECKOUT_CORE, BUNDLED_CORE):
        if os.path.isfile(os.path.join(d, "sd_replay.h")):
            return d
    raise RuntimeError(
        f"core sources not found: neither {CHECKOUT_CORE} (a checkout) nor {BUNDLED_CORE} (an sdist)"
    )


def core_files(src: str) -> tuple:
    return sorted(glob.glob(os.path.join(src, "*.cpp"))), sorted(glob.glob(os.path.join(src, "*.h")))


def c_api_names(src: str) -> list:
    """Functions declared inside the core headers' extern "C" blocks: what the library
    exports (MSVC exports nothing unless told; GCC and Clang export every global)."""
    names = set()
    for h in core_files(src)[1]:
        with open(h, encoding="utf-8") as fh:
            text = fh.read()
        for block in re.findall(r'extern "C" \{\n#endif\n(.*?)#ifdef __cplusplus\n\}', text, re.S):
            block = re.sub(r"//[^\n]*", "", block)
            names.update(re.findall(r"\b(sd_\w+)\s*\(", block))
    return sorted(names)


def lib_filename() -> str:
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    return LIB_NAME + ext


class BuildCore(build_ext):
    """Compiles the core and links it as a shared library (not a CPython extension)."""

    def get_ext_filename(self, fullname):
        return os.path.join(*fullname.split(".")[:-1], lib_filename())

    def get_export_symbols(self, ext):
        return ext.export_symbols

    def build_extension(self, ext):
        src = core_dir()
        cpp, hdr = core_files(src)
        out = self.get_ext_fullpath(ext.name)
        newest = max(os.path.getmtime(p) for p in cpp + hdr + [__file__])
        if not self.force and os.path.exists(out) and os.path.getmtime(out) >= newest:
            return
        ext.export_symbols = c_api_names(src)
        msvc = self.compiler.compiler_type == "msvc"
        flags = list(MSVC_FLAGS if msvc else UNIX_FLAGS)
        if msvc:
            os.makedirs(self.build_temp, exist_ok=True)
            compat = os.path.join(self.build_temp, "msvc_compat.h")
            with open(compat, "w") as fh:
                fh.write(MSVC_COMPAT)
            flags.append("/FI" + compat)
        objects = self.compiler.compile(
            cpp, output_dir=self.build_temp, include_dirs=[src], extra_postargs=flags, depends=hdr
        )
        os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
        self.compiler.link_shared_object(
            objects, out, export_symbols=ext.export_symbols, build_temp=self.build_temp, target_lang="c++"
        )


class SdistWithCore(sdist):
    """Copies the core sources into _core_src/ so that the sdist builds without a checkout."""

    def run(self):
        if os.path.isfile(os.path.join(CHECKOUT_CORE, "sd_replay.h")):
            shutil.rmtree(BUNDLED_CORE, ignore_errors=True)
            os.makedirs(BUNDLED_CORE)
            for p in sum(core_files(CHECKOUT_CORE), []):
                shutil.copy2(p, BUNDLED_CORE)
        core_dir()  # fails clearly when neither exists
        super().run()


class PlatformWheel(bdist_wheel):
    """py3-none-<platform>: the library does not depend on the Python version."""

    def get_tag(self):
        _, _, plat = super().get_tag()
        return "py3", "none", plat


if __name__ == "__main__":
    setup(
        ext_modules=[Extension(f"strapdown.{LIB_NAME}", sources=[])],
        cmdclass={"build_ext": BuildCore, "sdist": SdistWithCore, "bdist_wheel": PlatformWheel},
    )

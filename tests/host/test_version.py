"""One version source: host/strapdown/_version.py. pyproject.toml reads it (dynamic version),
the CLI prints it, the firmware's version string and CHANGELOG.md's newest release agree."""

import importlib.metadata
import pathlib
import re

import tomllib

import strapdown
from strapdown import _version, cli

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_package_metadata_and_cli_read_the_one_source(capsys):
    assert strapdown.__version__ == _version.__version__
    assert importlib.metadata.version("strapdown") == _version.__version__
    try:
        cli.main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert capsys.readouterr().out.strip() == f"strapdown {_version.__version__}"


def test_pyproject_does_not_type_the_version_again():
    meta = tomllib.loads((ROOT / "host" / "pyproject.toml").read_text())
    assert "version" not in meta["project"] and "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "strapdown._version.__version__"}


def test_firmware_version_string_matches():
    board = (ROOT / "firmware" / "src" / "board.h").read_text()
    m = re.search(r'#define\s+SD_FIRMWARE_VERSION\s+"strapdown-([^"]+)"', board)
    assert m, "SD_FIRMWARE_VERSION not found in firmware/src/board.h"
    assert m.group(1) == _version.__version__


def test_changelog_names_the_version():
    text = (ROOT / "CHANGELOG.md").read_text()
    releases = re.findall(r"^## \[?(\d+\.\d+\.\d+)\]?", text, flags=re.M)
    assert releases, "CHANGELOG.md has no release section (## 0.1.0 ...)"
    assert releases[0] == _version.__version__, releases

"""The package version, stated once: read by pyproject.toml (dynamic version), the CLI
(`strapdown --version`) and tests/host/test_version.py (checked against the firmware's
version string and CHANGELOG.md)."""

__version__ = "0.1.0"

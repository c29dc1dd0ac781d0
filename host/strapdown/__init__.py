"""Strapdown host tool: decode, verify, analyse and simulate GY-87 logs.

`strapdown.read_log(path)` -> `strapdown.log.Log` (docs/host.md, "Python API")."""
__version__ = "0.1.0"

from .log import Log, read_log  # noqa: E402,F401

"""Strapdown host tool: decode, verify, analyse and simulate GY-87 logs.

`strapdown.read_log(path)` -> `strapdown.log.Log` (docs/host.md, "Python API")."""

from ._version import __version__
from .log import Log, read_log

__all__ = ["Log", "__version__", "read_log"]

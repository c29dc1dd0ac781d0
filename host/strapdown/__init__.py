"""Strapdown host tool: decode, verify, analyse and simulate GY-87 logs."""

from ._version import __version__
from .logfile import Log

__all__ = ["Log", "__version__", "read_log"]


def read_log(path, **kwargs) -> Log:
    """Open a Strapdown log (SD file or serial capture); see strapdown.logfile.Log."""
    return Log.open(path, **kwargs)

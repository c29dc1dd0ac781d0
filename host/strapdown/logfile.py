"""Alias of strapdown.log.reader (the reader), for code written against the old name."""
from .log.integrity import *  # noqa: F401,F403
from .log.reader import *  # noqa: F401,F403
from .log.reader import Log, LogHeader, unwrap_u32  # noqa: F401
from .log.scanner import CRC_RESIDUE  # noqa: F401


def read_log(path, **kwargs):
    return Log.open(path, **kwargs)

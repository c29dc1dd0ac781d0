"""Alias of strapdown.log.writer (the writer), for code written against the old name."""
from .log.writer import *  # noqa: F401,F403

"""Alias of strapdown.log.format (the byte layout), for code written against the old name."""
from .log.format import *  # noqa: F401,F403

"""The Strapdown log library: format (dtypes, constants, header rules), the one block
scanner, the reader (`Log`), the writer, the integrity report and `verify`.

    import strapdown
    log = strapdown.read_log("LOG00042.BIN")
    log.integrity.verdict()          # 'OK' / 'WARN' / 'FAIL'
    d = log.calibrated()             # physical units with the logged calibration
    df = log.to_pandas()             # optional extra: pandas

docs/host.md ("Python API") has the examples, docs/log-format.md the bytes.
"""

from . import format  # noqa: F401
from .integrity import IntegrityReport  # noqa: F401
from .reader import Log, LogHeader, unwrap_u32  # noqa: F401
from .scanner import BlockScanner, block_ok, iter_blocks, scan_bytes  # noqa: F401


def read_log(path, **kwargs) -> Log:
    """Open a Strapdown log (SD file, card image, serial capture, pipe, '-' for stdin)."""
    return Log.open(path, **kwargs)


from . import verify  # noqa: E402,F401
from .verify import verify_log  # noqa: E402,F401

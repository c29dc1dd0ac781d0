"""Skip accounting for the host and rig tests: every skip (and any xfail) is listed at the
end of the run; with STRAPDOWN_STRICT_SKIPS=1 (`make test`) a skip whose reason is not on
ALLOWED_SKIPS, or any xfail, fails the run. A missing build step or a broken import then
shows as a failure, not as a quiet skip."""

import os
import re

import pytest

# (pattern of the skip reason, why it is allowed)
ALLOWED_SKIPS = (
    (
        re.compile(r"\bSdFat\b"),
        "SdFat (a PlatformIO library, not a Debian package) is absent: no SD image",
    ),
)

_SKIPS = []  # (nodeid, reason, allowed)


def _reason(report) -> str:
    lr = report.longrepr
    if isinstance(lr, tuple) and len(lr) == 3:
        return str(lr[2]).removeprefix("Skipped: ")
    return str(lr)


def allowed(reason: str) -> bool:
    return any(p.search(reason) for p, _ in ALLOWED_SKIPS)


def _record(report):
    if hasattr(report, "wasxfail"):
        _SKIPS.append((report.nodeid, f"xfail: {report.wasxfail}", False))
    elif report.skipped:
        reason = _reason(report)
        _SKIPS.append((report.nodeid, reason, allowed(reason)))


def pytest_runtest_logreport(report):
    if report.skipped or hasattr(report, "wasxfail"):
        _record(report)


def pytest_collectreport(report):
    if report.skipped:
        _record(report)


def _strict() -> bool:
    return os.environ.get("STRAPDOWN_STRICT_SKIPS") == "1"


def pytest_sessionfinish(session, exitstatus):
    if _strict() and any(not ok for _, _, ok in _SKIPS) and exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """After pytest's own summaries (outermost wrapper): the skip list ends the report."""
    result = yield
    tr = terminalreporter
    tr.section(f"skip list ({len(_SKIPS)})")
    for nodeid, reason, ok in _SKIPS:
        tr.write_line(f"{'allowed ' if ok else 'NOT ALLOWED '} {nodeid}: {reason}")
    bad = [s for s in _SKIPS if not s[2]]
    if not _SKIPS:
        tr.write_line("no skips")
    elif bad:
        verdict = "fails the run" if _strict() else "would fail `make test` (STRAPDOWN_STRICT_SKIPS=1)"
        tr.write_line(
            f"{len(bad)} skip(s) not on the allow-list (tests/conftest.py ALLOWED_SKIPS): {verdict}"
        )
    return result

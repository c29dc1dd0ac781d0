"""The product speaks of itself: code, docs and config describe the logger and its tools,
not the process that built them. `git grep` over the tracked files for the process words
of PROCESS_WORDS (issue numbers, the people and work periods behind a change, a
contributors' file that does not exist; history goes to CHANGELOG.md, which is exempt), and
for the documentation contradictions fixed once."""

import pathlib
import re
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXEMPT = {"CHANGELOG.md", "tests/host/test_product_text.py"}
# (pattern, what it catches); identifiers such as pytest's `session` argument are not prose
PROCESS_WORDS = (
    (r"\bissues? ?#?[0-9]+", "an issue number"),
    (r"(?<![(\w.])sessions?\b(?![.(\w])", "a session"),
    (r"\bown[e]rs?\b", "a role of a person (own-er)"),  # [e]: the pattern does not name itself
    (r"\bengin[e]ers?\b", "a role of a person (engin-eer)"),
    (r"DEVELOPERS\.md", "a DEVELOPERS.md that does not exist"),
)
# statements that contradicted the code: (pattern, where, why)
CONTRADICTIONS = (
    (r"0 until implemented", ".", "the quaternion field is filled by the qf image"),
    (
        r"quaternion filter[^.\n]*is not in the UNO image",
        ".",
        "the qf image carries it (make firmware-qf)",
    ),
    (
        r"compensated (pressure|temperature)",
        "firmware/lib/strapdown/sd_log.h",
        "a format 1.1 record holds the BMP180's raw UP / UT; the reader compensates",
    ),
    (
        r"`stream` \| 0/1: also print",
        "docs",
        "the firmware stores `stream` but prints no status line",
    ),
    (
        r"\[env:uno\] \(firmware\), \[env:native\]",
        "docs",
        "platformio.ini has uno, uno_serial, uno_qf, native",
    ),
)


def _grep(pattern: str, where: str = ".") -> list:
    if not shutil.which("git") or not (ROOT / ".git").exists():
        pytest.fail("the product-text check needs git and the checkout's .git")
    r = subprocess.run(
        ["git", "grep", "-n", "-I", "-i", "-P", pattern, "--", where],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode in (0, 1), r.stderr
    return [ln for ln in r.stdout.splitlines() if ln.split(":", 1)[0] not in EXEMPT]


@pytest.mark.parametrize(("pattern", "what"), PROCESS_WORDS, ids=[w for _, w in PROCESS_WORDS])
def test_no_process_words(pattern, what):
    hits = _grep(pattern)
    assert not hits, f"{len(hits)} line(s) name {what}:\n" + "\n".join(hits[:60])


@pytest.mark.parametrize(("pattern", "where", "why"), CONTRADICTIONS, ids=[p for p, _, _ in CONTRADICTIONS])
def test_no_known_contradiction(pattern, where, why):
    hits = _grep(pattern, where)
    assert not hits, f"contradicts the code ({why}):\n" + "\n".join(hits)


def test_the_patterns_catch_what_they_should():
    assert re.search(PROCESS_WORDS[0][0], "the goal of iss" "ue 7", re.I)
    assert re.search(PROCESS_WORDS[0][0], "(iss" "ue #6)", re.I)
    assert re.search(PROCESS_WORDS[1][0], "shared by 8 sess" "ions (load", re.I)
    assert not re.search(PROCESS_WORDS[1][0], "def pytest_sessionfinish(session, exitstatus):", re.I)
    assert not re.search(PROCESS_WORDS[1][0], "session.exitstatus = 1", re.I)
    assert re.search(PROCESS_WORDS[2][0], "Own" "er: firmware", re.I)

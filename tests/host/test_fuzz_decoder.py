"""Short CI version of the host fuzz campaign: the log decoder and `verify`
on seeded mutated/truncated logs. The long campaign (`make reliability`) runs >= 1,000,000
decoder inputs; a failing input found there is saved under build/reliability/fuzz-failures/.
"""

import numpy as np
import pytest

import strapdown.log.writer  # noqa: F401
from strapdown_tools.reliability import fuzz, mutate


@pytest.fixture(scope="module")
def bases():
    return [fuzz.Base(n, d) for n, d in fuzz.base_logs(seed=6)]


def _describe(st):
    return "; ".join(
        f"{'+'.join(f['kinds'])}: {f['unhandled'] or ''} corrupted={f['corrupted']} "
        f"lost={f['lost']} ({f['file']})"
        for f in st["failures"][:5]
    )


def test_bases_are_clean_logs(bases):
    assert len(bases) >= 5
    for b in bases:
        assert b.n_records > 0 and b.blocks


def test_mutators_are_bounded_and_deterministic(bases):
    for b in bases:
        r1, r2 = np.random.default_rng(1), np.random.default_rng(1)
        for _ in range(200):
            d1, k1, f1 = mutate.mutate(r1, b.data)
            d2, k2, f2 = mutate.mutate(r2, b.data)
            assert d1 == d2 and k1 == k2 and f1 == f2
            assert len(d1) <= len(b.data) + 3 * mutate.MAX_GROWTH


def test_intact_block_oracle(bases):
    b = bases[0]
    cut = b.data[: 512 * 3 + 100]
    assert mutate.intact_blocks(b.blocks, cut) == [
        0,
        1,
    ]  # header + 2 data blocks survive (blocks list: data only)


def test_decoder_fuzz_short(tmp_path):
    st = fuzz.fuzz_chunk("decoder", seed=11, n_cases=3000, fail_dir=str(tmp_path))
    assert st["cases"] == 3000
    assert st["unhandled"] == 0, _describe(st)  # only LogFormatError, only without a header
    assert st["corrupted"] == 0, _describe(st)  # never a corrupted sample accepted
    assert st["recovered"] == st["expected"], _describe(st)  # every intact block recovered
    assert st["timeouts"] == 0


def test_verify_fuzz_short(tmp_path):
    st = fuzz.fuzz_chunk("verify", seed=12, n_cases=300, fail_dir=str(tmp_path))
    assert st["cases"] == 300
    assert st["unhandled"] == 0, _describe(st)
    assert st["timeouts"] == 0


def test_verify_accepts_the_unmutated_bases(bases):
    from strapdown.log import Log, verify

    for b in bases:
        rep = verify.verify_log(Log.from_bytes(b.data), replay=False)
        assert isinstance(rep, dict) and "ok" in rep

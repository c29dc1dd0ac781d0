#!/usr/bin/env bash
# The package as a user installs it: builds the sdist, then the wheel FROM the sdist (so the
# sdist must carry the core sources), installs the wheel into a fresh virtual environment
# outside the checkout with no C/C++ compiler on PATH, and runs `strapdown verify` there on
# the golden log and a rig log: replay bit-exact, barometer compensated (not NaN).
# Usage: .ci/check-wheel.sh RIG_LOG   (make test-wheel)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=$ROOT/.venv/bin/python
OUT=$ROOT/build/wheel
RIG_LOG=$(realpath "${1:?usage: check-wheel.sh RIG_LOG}")
BASE_PY=$("$PY" -c 'import sys; print(sys._base_executable)')

WORK=$(mktemp -d "${TMPDIR:-/tmp}/strapdown-wheel.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
case "$WORK/" in "$ROOT"/*) echo "check-wheel: $WORK is inside the checkout" >&2; exit 1 ;; esac

echo "== sdist, then the wheel from the sdist"
rm -rf "$OUT/dist" host/_core_src
mkdir -p "$OUT/dist"
(cd "$ROOT" && "$PY" -m build -q --sdist --no-isolation -o "$OUT/dist" host >/dev/null)
SDIST=$(ls "$OUT"/dist/strapdown-*.tar.gz)
tar -tzf "$SDIST" > "$WORK/sdist.txt"
grep -q "/_core_src/sd_replay.cpp$" "$WORK/sdist.txt" || { echo "check-wheel: the sdist lacks the core sources" >&2; exit 1; }
(cd "$WORK" && "$PY" -m pip wheel -q --no-deps --no-build-isolation -w "$OUT/dist" "$SDIST")
WHEEL=$(ls "$OUT"/dist/strapdown-*.whl)
echo "   $(basename "$SDIST") -> $(basename "$WHEEL")"

echo "== fresh virtual environment in $WORK (dependencies from build/wheel/wheelhouse)"
"$BASE_PY" -m venv "$WORK/venv"
if ! "$WORK/venv/bin/pip" install -q --no-index --find-links "$OUT/wheelhouse" "$WHEEL" 2>/dev/null; then
  "$PY" -m pip download -q -d "$OUT/wheelhouse" --only-binary=:all: "$WHEEL"
  "$WORK/venv/bin/pip" install -q --no-index --find-links "$OUT/wheelhouse" "$WHEEL"
fi

# PATH: the venv's bin and a copy of /usr/bin without any compiler or compiler driver
mkdir -p "$WORK/bin"
for f in /usr/bin/*; do
  case "$(basename "$f")" in
    cc | c++ | cpp | gcc* | g++* | clang* | *-gcc* | *-g++* | *-cc | *-c++ | *-cpp* | ld | ld.* | *-ld | *-ld.*) ;;
    *) ln -s "$f" "$WORK/bin/" ;;
  esac
done
NOCC_PATH="$WORK/venv/bin:$WORK/bin"
for c in cc c++ gcc g++ clang clang++ ld; do
  if env PATH="$NOCC_PATH" bash -c "command -v $c" >/dev/null 2>&1; then
    echo "check-wheel: $c is still on the stripped PATH" >&2; exit 1
  fi
done
cp "$ROOT/tests/data/golden_v1.bin" "$WORK/golden.bin"
cp "$RIG_LOG" "$WORK/rig.bin"
cp "$ROOT/tests/data/golden_v1.replay.json" "$ROOT/.ci/wheel_smoke.py" "$WORK/"
run() { (cd "$WORK" && env -i HOME="$WORK" LANG=C.UTF-8 PATH="$NOCC_PATH" "$@"); }

echo "== strapdown in the fresh environment (no compiler, no checkout)"
run strapdown --version
run python wheel_smoke.py golden.bin golden_v1.replay.json     # what cibuildwheel runs per platform
run python - <<'EOF'
import os, sys
import strapdown.core as core
lib = core.library_path()
assert lib.startswith(sys.prefix) and os.path.isfile(lib), lib
assert not os.path.isdir(core._CHECKOUT_CORE), core._CHECKOUT_CORE
print("   core library:", lib)
EOF
# golden_v1.bin is the format's test vector (synthetic filter outputs, deliberate damage):
# the installed package must report exactly what the checkout reports, barometer included.
"$PY" -m strapdown.cli verify --json "$WORK/golden.bin" > "$WORK/golden.expected.json" || true
"$PY" -c 'import strapdown, numpy as np, sys; np.save(sys.argv[1], strapdown.read_log(sys.argv[2]).baro_pa)' \
  "$WORK/golden.expected.npy" "$WORK/golden.bin"
# the rig log is a real run of the firmware: it must verify, replay bit-exact included
for log in golden.bin rig.bin; do
  run strapdown verify "$log" | sed 's/^/   /' || true
  run strapdown verify --json "$log" > "$WORK/$log.json" || true
  run python - "$log" <<'EOF'
import json, sys
import numpy as np
import strapdown
name = sys.argv[1]
rep = json.load(open(name + ".json"))
checks = {c["name"]: c for c in rep["checks"]}
p = strapdown.read_log(name).baro_pa
tail = p[len(p) // 2:]                      # NaN only before the first reading
assert len(tail) and np.isfinite(tail).all(), tail[:3]
if name == "golden.bin":
    expected = json.load(open("golden.expected.json"))
    rep.pop("file"), expected.pop("file")                     # the path given on the command line
    assert rep == expected, "verify differs from the checkout's"
    assert np.array_equal(p, np.load("golden.expected.npy"), equal_nan=True), "barometer differs"
    print(f"   {name}: report identical to the checkout's; barometer {tail.min():.0f} Pa compensated")
else:
    assert rep["ok"] and checks["replay"]["ok"], checks["replay"]["detail"]
    assert 30000 < tail.min() <= tail.max() < 120000, tail[:3]           # a plausible pressure
    print(f"   {name}: verify OK, {checks['replay']['detail']}; barometer {tail.min():.0f}..{tail.max():.0f} Pa")
EOF
done
echo "check-wheel: OK"

#!/usr/bin/env bash
# Installs what Strapdown's offline path needs on Debian 12. Idempotent; quick when all is there.
set -euo pipefail
cd "$(dirname "$0")/.."
APT_PKGS="gcc-avr avr-libc binutils-avr arduino-core-avr simavr libsimavr-dev libelf-dev \
cmake g++ make libgtest-dev pkg-config mtools dosfstools exfatprogs python3 python3-venv python3-pip"
missing=""
for p in $APT_PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "setup: installing Debian packages:$missing"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing
fi
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  python3 -m venv .venv
fi
if ! .venv/bin/python -c "import strapdown, pytest, hypothesis, vqf, ahrs, imufusion" 2>/dev/null \
   || [ host/pyproject.toml -nt .venv/.strapdown-installed ]; then
  echo "setup: installing the host package with its test and analysis extras"
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q -e "host[test,analysis]"
  touch .venv/.strapdown-installed
fi
echo "setup: ok"

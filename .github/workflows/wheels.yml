# Wheels of the host package for Linux, macOS and Windows (cibuildwheel; its settings are
# [tool.cibuildwheel] in host/pyproject.toml). Each wheel carries the portable core compiled
# for its platform and is tested there with `strapdown verify` on the golden log.
name: wheels
on:
  push:
    tags: ["v*"]
  pull_request:
    paths: ["host/**", "firmware/lib/strapdown/**", ".github/workflows/wheels.yml"]
  workflow_dispatch:

jobs:
  wheels:
    name: wheel ${{ matrix.os }}
    runs-on: ${{ matrix.os }}
    strategy:
      fail-fast: false
      matrix:
        os: [ubuntu-latest, ubuntu-24.04-arm, macos-13, macos-14, windows-latest]
    steps:
      - uses: actions/checkout@v4
      - uses: pypa/cibuildwheel@v2.22.0
        with:
          package-dir: host
          output-dir: wheelhouse
      - uses: actions/upload-artifact@v4
        with:
          name: wheel-${{ matrix.os }}
          path: wheelhouse/*.whl

  sdist:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - run: pipx run build --sdist --outdir dist host
      - uses: actions/upload-artifact@v4
        with:
          name: sdist
          path: dist/*.tar.gz

# Checks run on the files of each commit (`pre-commit install` once; `make lint` runs the
# same tools over the whole tree). Local hooks only: the tools come from .venv (ruff, pinned
# in host/pyproject.toml's dev extra) and Debian (clang-format), nothing is fetched.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check (host/pyproject.toml)
        entry: .venv/bin/ruff check --config host/pyproject.toml --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format (host/pyproject.toml)
        entry: .venv/bin/ruff format --config host/pyproject.toml
        language: system
        types: [python]
      - id: clang-format
        name: clang-format (.clang-format)
        entry: clang-format -i
        language: system
        types_or: [c, c++]
        files: ^(firmware|rig|tests/native|tests/rig)/

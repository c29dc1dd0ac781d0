"""The package's layers point one way: the library (strapdown.log, core, analysis, sim, plots)
sits below strapdown.commands (argparse and printing only), and the developer tooling in
tools/ sits outside the user's package. Checked on the source (ast), every import counted,
also those inside functions:

* nothing outside strapdown/commands (and cli.py, the dispatcher) imports strapdown.commands;
  neither do the tools;
* no package module imports the tools (strapdown_tools);
* imports sit at the top of each file; inside a function only an optional extra or a
  platform-specific module (OPTIONAL_IMPORTS) may be imported;
* the user CLI has no developer command.
"""

import ast
import pathlib

import pytest

from strapdown import cli

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "host" / "strapdown"
TOOLS = ROOT / "tools" / "strapdown_tools"
# importable on demand only: optional extras of the package (pyproject extras), libraries the
# tools drive, and modules that exist on some platforms only
OPTIONAL_IMPORTS = {
    "matplotlib",
    "pandas",
    "xarray",
    "h5py",
    "vqf",
    "ahrs",
    "imufusion",
    "resource",
}


def _module_name(path: pathlib.Path) -> str:
    base = PACKAGE.parent if path.is_relative_to(PACKAGE) else TOOLS.parent
    parts = list(path.relative_to(base).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_package(path: pathlib.Path) -> bool:
    return path.name == "__init__.py"


def imports(path: pathlib.Path):
    """(absolute module name, line, at top level?) of every import in the file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    mod = _module_name(path)
    pkg = mod if _is_package(path) else mod.rpartition(".")[0]
    top = {id(n) for n in tree.body}
    top |= {id(n) for s in tree.body if isinstance(s, (ast.If, ast.Try)) for n in ast.walk(s)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if node.module is None or node.level:
                # `from . import x`: each name may be a module
                out += [(f"{name}.{a.name}", node.lineno, id(node) in top) for a in node.names]
            out.append((name, node.lineno, id(node) in top))
    return out


def _files(root):
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def _rel(p):
    return str(p.relative_to(ROOT))


LIBRARY = [p for p in _files(PACKAGE) if not p.is_relative_to(PACKAGE / "commands") and p.name != "cli.py"]
ALL_FILES = _files(PACKAGE) + _files(TOOLS)


def _imports_commands(name: str) -> bool:
    return name == "strapdown.commands" or name.startswith("strapdown.commands.")


@pytest.mark.parametrize("path", LIBRARY + _files(TOOLS), ids=_rel)
def test_library_and_tools_do_not_import_commands(path):
    bad = sorted({f"line {ln}: {name}" for name, ln, _ in imports(path) if _imports_commands(name)})
    assert not bad, f"{_rel(path)} imports the command layer: " + "; ".join(bad)


@pytest.mark.parametrize("path", _files(PACKAGE), ids=_rel)
def test_package_does_not_import_tools(path):
    bad = sorted(
        {
            f"line {ln}: {name}"
            for name, ln, _ in imports(path)
            if name.split(".")[0] in ("strapdown_tools", "tools")
        }
    )
    assert not bad, f"{_rel(path)} imports the developer tools: " + "; ".join(bad)


@pytest.mark.parametrize("path", ALL_FILES, ids=_rel)
def test_imports_are_at_the_top(path):
    bad = sorted(
        {
            f"line {ln}: {name}"
            for name, ln, top in imports(path)
            if not top and name.split(".")[0] not in OPTIONAL_IMPORTS
        }
    )
    assert not bad, f"{_rel(path)} imports inside a function: " + "; ".join(bad)


def test_the_checker_sees_relative_and_nested_imports(tmp_path, monkeypatch):
    """The rule cannot pass vacuously: a nested relative import of commands is found."""
    pkg = tmp_path / "strapdown" / "sim"
    pkg.mkdir(parents=True)
    f = pkg / "x.py"
    f.write_text("import os\n\ndef g():\n    from ..commands import verify\n    import pandas\n")
    monkeypatch.setattr(f"{__name__}.PACKAGE", tmp_path / "strapdown")
    got = imports(f)
    assert ("os", 1, True) in got
    assert ("strapdown.commands.verify", 4, False) in got and (
        "pandas",
        5,
        False,
    ) in got
    assert any(_imports_commands(n) for n, _, _ in got)


def test_user_cli_has_no_developer_commands():
    names = set(cli.build_parser()._subparsers._group_actions[0].choices)
    assert {"verify", "info", "export", "plot"} <= names
    assert not names & {"reliability", "bench", "qf-eval", "qf_eval"}, names

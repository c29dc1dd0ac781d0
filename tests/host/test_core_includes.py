"""The portable core (firmware/lib/strapdown) has no include cycle between its modules.

A module is sd_X.h + sd_X.cpp; it depends on every sd_Y.h that either file includes.
A cycle (sd_a -> sd_b -> sd_a, through headers or sources) means two concepts that cannot
be understood, tested or changed apart, so any cycle fails here. The module order of
docs/architecture.md (each module includes only modules listed above it) is checked too,
so that table stays true."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CORE = ROOT / "firmware" / "lib" / "strapdown"
INCLUDE = re.compile(r'^\s*#\s*include\s+"(sd_\w+)\.h"', re.M)


def module_graph(core=CORE):
    """{module: set of modules it includes} over the .h and .cpp files of `core`."""
    graph = {}
    for path in sorted(core.glob("sd_*.[hc]*")):
        if path.suffix not in (".h", ".cpp"):
            continue
        mod = path.stem
        deps = graph.setdefault(mod, set())
        for dep in INCLUDE.findall(path.read_text()):
            if dep != mod:
                deps.add(dep)
    return graph


def find_cycles(graph):
    """Every elementary cycle's strongly connected component with more than one module,
    or a module including itself (Tarjan's algorithm); [] when the graph is acyclic."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_cycles():
    # the check itself must be able to fail
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"a"}}) == [["a"]]
    assert find_cycles({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_module_graph_reads_headers_and_sources(tmp_path):
    (tmp_path / "sd_a.h").write_text('#include "sd_b.h"\n#include <stdint.h>\n')
    (tmp_path / "sd_a.cpp").write_text('#include "sd_a.h"\n#include "sd_c.h"\n')
    (tmp_path / "sd_b.h").write_text("")
    (tmp_path / "sd_c.cpp").write_text('  #  include "sd_a.h"\n')
    g = module_graph(tmp_path)
    assert g == {"sd_a": {"sd_b", "sd_c"}, "sd_b": set(), "sd_c": {"sd_a"}}
    assert find_cycles(g) == [["sd_a", "sd_c"]]


def test_core_has_no_include_cycle():
    graph = module_graph()
    assert len(graph) >= 20, sorted(graph)
    assert find_cycles(graph) == []
    missing = {d for deps in graph.values() for d in deps} - set(graph)
    assert not missing, f"includes of headers that are not in the core: {missing}"


def test_architecture_doc_lists_the_modules_bottom_up():
    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\s*\|\s*(`sd_\w+`(?:,\s*`sd_\w+`)*)\s*\|", text, re.M)
    order = []
    for row in rows:
        order += re.findall(r"`(sd_\w+)`", row)
    graph = module_graph()
    assert set(order) == set(graph), (set(graph) - set(order), set(order) - set(graph))
    pos = {m: i for i, m in enumerate(order)}
    for mod, deps in graph.items():
        for dep in deps:
            assert pos[dep] < pos[mod], f"{mod} includes {dep}, listed below it in docs/architecture.md"

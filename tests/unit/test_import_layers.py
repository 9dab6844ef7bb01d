"""The package layers of docs/architecture.md, read from the imports of every library module and node.

Imports only run downward; no package imports one of its own layer; the car's packages never import
the simulator; no library imports from tools/, tests/ or bench/; no module imports run in a circle;
each package.xml declares exactly the stack's packages its code imports.
"""
import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"

# Layer of each Python-importing package: lower numbers sit lower. Messages are interfaces (0).
LAYERS = {
    "minicity_msgs": 0, "ackermann_msgs": 0,
    "minicity_common": 1,
    "minicity_sim": 2, "failure_injection": 2,
    "minicity_autonomy": 3, "minicity_hardware": 3,
    "intersection_manager": 4,
    "minicity_learning": 5,
    "minicity_experiments": 6,
}
CAR_PACKAGES = ("minicity_autonomy", "failure_injection", "minicity_hardware")
FORBIDDEN_TOP = ("tests", "bench", "tools", "minicity_ros", "minicity_cli", "conftest")


def _sources():
    """(package, module name, path) of every library module and node file under src/."""
    out = []
    for pkg_dir in sorted(p for p in SRC.iterdir() if (p / "package.xml").is_file()):
        pkg = pkg_dir.name
        for path in sorted((pkg_dir / "src").rglob("*.py")) if (pkg_dir / "src").is_dir() else []:
            rel = path.relative_to(pkg_dir / "src").with_suffix("")
            parts = [x for x in rel.parts if x != "__init__"]
            out.append((pkg, ".".join(parts), path))
        for path in sorted((pkg_dir / "nodes").glob("*")) if (pkg_dir / "nodes").is_dir() else []:
            if path.is_file():
                out.append((pkg, f"{pkg}.nodes.{path.name}", path))
    return out


def _imports(path: Path, module: str):
    """Absolute names of every module ``path`` imports (top level or inside functions)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: -node.level] if not path.name == "__init__.py" else module.split(".")
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module
            names.append(prefix)
            names += [f"{prefix}.{a.name}" for a in node.names]
    return names


SOURCES = _sources()
MODULES = {m for _, m, _ in SOURCES}


def _violations():
    bad, graph = [], {}
    for pkg, module, path in SOURCES:
        edges = graph.setdefault(module, set())
        for name in _imports(path, module):
            top = name.split(".")[0]
            where = f"{path.relative_to(SRC.parent)} imports {name}"
            if top in FORBIDDEN_TOP:
                bad.append(f"{where}: libraries and nodes never import from tools/, tests/ or bench/")
                continue
            if name in MODULES:
                edges.add(name)
            if top not in LAYERS or top == pkg:
                continue
            if pkg in CAR_PACKAGES and top == "minicity_sim":
                bad.append(f"{where}: the car's packages never depend on the simulator")
            elif LAYERS[top] >= LAYERS[pkg]:
                bad.append(f"{where}: {top} (layer {LAYERS[top]}) is not below {pkg} (layer {LAYERS[pkg]})")
    return bad, graph


def test_every_package_has_a_layer():
    packages = {pkg for pkg, _, _ in SOURCES}
    assert packages <= set(LAYERS), f"add {sorted(packages - set(LAYERS))} to LAYERS and docs/architecture.md"
    assert len(SOURCES) > 50   # the scan found the stack


def test_imports_run_downward():
    bad, _ = _violations()
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    _, graph = _violations()
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("pkg", sorted({pkg for pkg, _, _ in SOURCES}))
def test_package_xml_declares_what_the_code_imports(pkg):
    imported = set()
    for p, module, path in SOURCES:
        if p == pkg:
            imported |= {n.split(".")[0] for n in _imports(path, module)}
    ours = (imported & set(LAYERS)) - {pkg}
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    declared = {e.text.strip() for tag in ("depend", "exec_depend", "build_depend") for e in root.iter(tag)}
    declared_ours = declared & set(LAYERS)
    assert ours <= declared, f"{pkg}/package.xml misses {sorted(ours - declared)}"
    assert declared_ours <= ours, f"{pkg}/package.xml declares {sorted(declared_ours - ours)} but never imports them"


def test_a_violation_is_reported(tmp_path, monkeypatch):
    """The scan itself can fail: an upward import in a car module is caught."""
    fake = tmp_path / "fake.py"
    fake.write_text("from minicity_sim.world import World\nfrom minicity_experiments import cli\n")
    monkeypatch.setattr(__import__(__name__), "SOURCES", [("minicity_autonomy", "minicity_autonomy.fake", fake)])
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    bad, _ = _violations()
    assert any("minicity_sim.world: the car's packages never depend on the simulator" in b for b in bad)
    assert any("minicity_experiments (layer 6) is not below minicity_autonomy" in b for b in bad)

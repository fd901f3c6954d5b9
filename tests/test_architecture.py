"""Facts about the layout a newcomer can check: layers, import loops, a controller core free of MuJoCo."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("cairn", "robots", "scenarios", "library", "planner", "controller")

# What each package may import, bottom up: the error root and the stop signals (cairn.errors, cairn.signals)
# below everything, then the robots, the scenarios, the library, and the planner and controller on top. The
# dispatcher (the rest of cairn) finds the packages' commands through entry points and imports none of them.
BASE = {"cairn.errors", "cairn.signals"}
ALLOWED = {
    "cairn": {"cairn"},
    "robots": BASE | {"robots"},
    "scenarios": BASE | {"robots", "scenarios"},
    "library": BASE | {"robots", "scenarios", "library"},
    "planner": BASE | {"robots", "scenarios", "library", "planner"},
    "controller": BASE | {"robots", "scenarios", "library", "controller"},
}

# Inside the controller: the core never imports the simulation or the harness; the simulation never imports
# the harness.
CONTROLLER_LAYERS = {
    "controller.trusted": set(),
    "controller.scaling": set(),
    "controller.options": set(),
    "controller.state": {"controller.errors", "controller.trusted"},
    "controller.control": {
        "controller.errors",
        "controller.trusted",
        "controller.scaling",
        "controller.options",
        "controller.state",
        "controller.control",
    },
    "controller.sim": {
        "controller.errors",
        "controller.trusted",
        "controller.scaling",
        "controller.state",
        "controller.sim",
    },
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for package in PACKAGES for p in sorted((ROOT / package).rglob("*.py"))}


def _imports(path: Path, module: str, known: set[str]) -> set[str]:
    """Every cairn module ``path`` imports, at any depth of the file (functions, TYPE_CHECKING blocks too)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        for name in names:
            while name and name not in known:
                name = name.rpartition(".")[0]
            if name and name != module:
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    known = set(modules)
    return {name: _imports(path, name, known) for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for succ in graph.get(node, ()):
            if succ not in index:
                visit(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def _package_of(module: str) -> str:
    return module.split(".")[0]


def test_the_graph_sees_the_imports_it_should() -> None:
    graph = _graph()
    assert "controller.control.mpc" in graph
    assert "controller.state" in graph["controller.control.mpc"]
    assert "robots.model" in graph["controller.control.mpc"]


def test_no_import_loop_in_the_tree() -> None:
    # Imports inside functions and TYPE_CHECKING blocks count too: a loop there is still a loop in the design.
    # A package's __init__ that only documents itself imports nothing, so parent-child edges do not appear.
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_loop() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("package", PACKAGES)
def test_dependencies_point_one_way(package: str) -> None:
    bad = {
        (module, target)
        for module, targets in _graph().items()
        if _package_of(module) == package
        for target in targets
        if not _allowed(target, ALLOWED[package])
    }
    assert bad == set()


def _allowed(target: str, allowed: set[str]) -> bool:
    return any(target == a or target.startswith(a + ".") for a in allowed)


@pytest.mark.parametrize("layer", sorted(CONTROLLER_LAYERS))
def test_controller_layers(layer: str) -> None:
    bad = set()
    for module, targets in _graph().items():
        if module != layer and not module.startswith(layer + "."):
            continue
        for target in targets:
            if _package_of(target) != "controller" or target == "controller":
                continue
            if not any(
                target == allowed or target.startswith(allowed + ".") for allowed in CONTROLLER_LAYERS[layer]
            ):
                bad.add((module, target))
    assert bad == set()


BLOCK_MUJOCO = """
import importlib, pkgutil, sys

class Block:
    def find_spec(self, name, path, target=None):
        if name == "mujoco" or name.startswith("mujoco."):
            raise ImportError("mujoco is blocked in this test")
        return None

sys.meta_path.insert(0, Block())
import controller.control, controller.state
names = ["controller.trusted", "controller.scaling", "controller.state"] + [
    "controller.control." + m.name for m in pkgutil.iter_modules(controller.control.__path__)
]
for name in names:
    importlib.import_module(name)
print(len(names))
"""


def test_the_controller_core_imports_without_mujoco() -> None:
    result = subprocess.run(
        [sys.executable, "-c", BLOCK_MUJOCO],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) >= 9


def test_the_block_really_blocks_mujoco() -> None:
    script = BLOCK_MUJOCO.replace(
        "import controller.control, controller.state", "import controller.sim.world"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120, check=False
    )
    assert result.returncode != 0
    assert "mujoco is blocked" in result.stderr

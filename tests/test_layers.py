"""Imports flow one way: each layer imports only the layers before it, and no module circle exists.

    perception -> sim -> clip -> relevancy -> models -> training -> viz -> experiments

perception holds the conventions both sides share (geometry, Observation, Action, instruction
templates); sim is the benchmark. The method does not see the simulator: clip (except its
``pretrain`` wing, which renders training scenes), relevancy and models never import sim.
The top-level modules (cli, quickstart, relevancy_report, config, io) sit outside the layers.
"""
import ast
from pathlib import Path

import gem_lite

ORDER = ["perception", "sim", "clip", "relevancy", "models", "training", "viz", "experiments"]
SIM_USERS = ("sim", "clip.pretrain", "training", "viz", "experiments")
"""The only packages that may import gem_lite.sim."""
ROOT = Path(gem_lite.__file__).parent


def module_name(path: Path) -> str:
    """gem_lite/clip/pretrain/data.py -> 'clip.pretrain.data'; a package's __init__ -> the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").exists() or (path / "__init__.py").exists()


def imported_modules(path: Path) -> set[str]:
    """Every gem_lite module ``path`` imports (relative to gem_lite, e.g. 'sim.env'), anywhere in
    the file: a lazy import inside a function is still a dependency."""
    package = list(path.relative_to(ROOT).parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                base = package[: len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").startswith("gem_lite"):
                module = node.module.removeprefix("gem_lite").lstrip(".")
            else:
                continue
            for alias in node.names:  # "from . import tiny_clip" names a module, not a package attribute
                sub = f"{module}.{alias.name}" if module else alias.name
                found.add(sub if is_module(sub) else module)
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("gem_lite").lstrip(".") for a in node.names if a.name.startswith("gem_lite")}
    return {m for m in found if m}


def import_graph() -> dict[str, set[str]]:
    return {module_name(p): imported_modules(p) for p in ROOT.rglob("*.py")}


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """'a imports b' for every import into a later layer and every forbidden import of sim."""
    bad = []
    for module, imports in sorted(graph.items()):
        layer = module.split(".")[0]
        for used in sorted(imports):
            target = used.split(".")[0]
            if layer in ORDER and target in ORDER and ORDER.index(target) > ORDER.index(layer):
                bad.append(f"{module} imports {used} (a later layer)")
            if target == "sim" and layer in ORDER and not any(module == u or module.startswith(u + ".")
                                                               for u in SIM_USERS):
                bad.append(f"{module} imports {used} (only {', '.join(SIM_USERS)} may import the simulator)")
    return bad


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every circle of module imports (depth-first search; a package counts as its __init__)."""
    cycles, state = [], {}

    def visit(module, stack):
        state[module] = "open"
        for used in sorted(graph.get(module, ())):
            if used not in graph:
                continue
            if state.get(used) == "open":
                cycles.append(stack[stack.index(used):] + [used])
            elif used not in state:
                visit(used, stack + [used])
        state[module] = "done"

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return cycles


def test_no_layer_imports_a_later_one_and_only_the_allowed_ones_import_sim():
    bad = layer_violations(import_graph())
    assert not bad, bad


def test_no_import_circle():
    cycles = import_cycles(import_graph())
    assert not cycles, cycles


def test_the_checker_sees_a_planted_relevancy_to_sim_import():
    """Mutation control: a relevancy module importing the simulator must fail the layer check."""
    fake = ROOT / "relevancy" / "_tmp_violation.py"
    fake.write_text("from ..sim import env\n")
    try:
        assert layer_violations(import_graph()) == [
            "relevancy._tmp_violation imports sim.env (only sim, clip.pretrain, training, viz, experiments may import the simulator)"]
    finally:
        fake.unlink()


def test_the_checker_sees_an_upward_import_and_a_circle():
    """Mutation controls: perception importing sim is an upward import; two modules importing
    each other (the old viz.plots <-> viz.plots_models) are a circle."""
    graph = import_graph()
    graph["perception._a"] = {"sim.env", "perception._b"}
    graph["perception._b"] = {"perception._a"}
    assert "perception._a imports sim.env (a later layer)" in layer_violations(graph)
    assert ["perception._a", "perception._b", "perception._a"] in import_cycles(graph)

"""The package's layers import only downwards: perception -> sim -> relevancy -> models -> training -> viz -> experiments."""
import ast
from pathlib import Path

import gem_lite

ORDER = ["perception", "sim", "relevancy", "models", "training", "viz", "experiments"]
ROOT = Path(gem_lite.__file__).parent


def imported_layers(path: Path) -> set[str]:
    layers = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level:  # relative: resolve against the file's package
                pkg = path.relative_to(ROOT).parts[:-1]
                base = list(pkg[: len(pkg) - node.level + 1])
                module = ".".join(base + ([module] if module else []))
                names = [module] + [f"{module}.{a.name}" for a in node.names]
            else:
                names = [module.removeprefix("gem_lite.")] if module.startswith("gem_lite") else []
        elif isinstance(node, ast.Import):
            names = [a.name.removeprefix("gem_lite.") for a in node.names if a.name.startswith("gem_lite")]
        for name in names:
            head = name.split(".")[0]
            if head in ORDER:
                layers.add(head)
    return layers


def test_no_layer_imports_a_later_one():
    bad = []
    for layer in ORDER:
        for path in (ROOT / layer).rglob("*.py"):
            for used in imported_layers(path):
                if ORDER.index(used) > ORDER.index(layer):
                    bad.append(f"{path.relative_to(ROOT)} imports gem_lite.{used}")
    assert not bad, bad


def test_the_checker_sees_a_violation(tmp_path):
    """Mutation control: a perception module importing the simulator must be caught."""
    fake = ROOT / "perception" / "_tmp_violation.py"
    fake.write_text("from ..sim import env\n")
    try:
        assert imported_layers(fake) == {"sim"}
    finally:
        fake.unlink()

"""The package layering reads top-down: every import in ``modbot/`` and ``app/`` points to its own layer or a
lower one, and no modules import each other in a circle (docs/architecture.md)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS: list[tuple[str, ...]] = [
    ("modbot", "modbot.paths", "modbot.cores", "modbot.retired", "modbot.runtime"),  # root, plain helpers
    ("modbot.design",),
    ("modbot.terrain",),
    ("modbot.sim",),
    ("modbot.learn",),
    ("modbot.control",),
    ("modbot.train",),
    ("modbot.evaluate", "modbot.compare", "modbot.bench", "modbot.sweep", "modbot.curb_trial", "modbot.export",
     "modbot.table2"),
    ("modbot.cli", "app"),
]
"""Bottom to top. A module belongs to the layer of its longest matching prefix."""

THIRD_PARTY_BANS = {"modbot.design": {"torch", "pybullet"}, "modbot.terrain": {"torch", "pybullet"},
                    "modbot.sim": {"torch"}, "modbot.runtime": {"torch", "pybullet"}}
"""Heavy libraries a layer must not need: the data layers load without a physics engine or torch."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def sources() -> dict[str, Path]:
    files = [*ROOT.joinpath("modbot").rglob("*.py"), *ROOT.joinpath("app").rglob("*.py")]
    return {module_name(p): p for p in sorted(files)}


def imports(path: Path, module: str) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for every import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    top = set(map(id, tree.body))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(alias.name, node.lineno, id(node) in top) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.append((base, node.lineno, id(node) in top))
            out += [(f"{base}.{alias.name}", node.lineno, id(node) in top) for alias in node.names]
    return out


def layer_of(module: str) -> int | None:
    best, rank = -1, None
    for k, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), k
    return rank


def test_every_module_has_a_layer():
    unplaced = [m for m in sources() if layer_of(m) is None]
    assert not unplaced, f"modules outside every layer (add them to LAYERS): {unplaced}"


def test_no_import_runs_up_the_layers():
    upward = []
    for module, path in sources().items():
        own = layer_of(module)
        for target, line, _ in imports(path, module):
            rank = layer_of(target) if target.split(".")[0] in ("modbot", "app") else None
            if rank is not None and rank > own:
                upward.append(f"{path.relative_to(ROOT)}:{line} {module} ({own}) imports {target} ({rank})")
    assert not upward, "imports that run up the layers:\n" + "\n".join(upward)


@pytest.mark.parametrize("layer", sorted(THIRD_PARTY_BANS))
def test_lower_layers_do_without_heavy_libraries(layer):
    found = []
    for module, path in sources().items():
        if module == layer or module.startswith(layer + "."):
            found += [f"{path.relative_to(ROOT)}:{line} imports {target}" for target, line, _ in imports(path, module)
                      if target.split(".")[0] in THIRD_PARTY_BANS[layer]]
    assert not found, "\n".join(found)


def test_no_modules_import_each_other_in_a_circle():
    """Module-level imports only: an import inside a function runs after both modules are loaded. Importing
    ``a.b.c`` also runs the ``__init__`` of each package on the way that is not already an ancestor of the
    importer."""
    known = sources()

    def loaded(importer: str, target: str) -> set[str]:
        parts = target.split(".")
        chain = {".".join(parts[:k]) for k in range(1, len(parts) + 1)}
        return {m for m in chain if m in known and m != importer and not importer.startswith(m + ".")}

    graph = {m: sorted({x for t, _, top in imports(p, m) if top for x in loaded(m, t)}) for m, p in known.items()}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                return path[path.index(t):] + [t]
            if t not in state:
                cycle = visit(t)
                if cycle:
                    return cycle
        path.pop()
        state[m] = 2
        return None

    for m in graph:
        if m not in state:
            cycle = visit(m)
            assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_checker_sees_an_upward_import(tmp_path):
    """The checks above can fail: an import of the trainer from the simulator layer is found and ranked."""
    sample = tmp_path / "modbot" / "sim" / "bad.py"
    sample.parent.mkdir(parents=True)
    sample.write_text("def f():\n    from modbot.train.trainer import Trainer\n")
    found = imports(sample, "modbot.sim.bad")
    assert ("modbot.train.trainer", 2, False) in found
    assert layer_of("modbot.sim.bad") < layer_of("modbot.train.trainer")

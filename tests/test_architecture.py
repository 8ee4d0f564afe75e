"""The package's layers, as README's flow line states them: imports only point down, and no two
modules import each other, counting the imports inside functions too."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "src" / "covert_hunt"

#: lowest first; a module may import its own layer and those before it
LAYERS = [
    {"covert_hunt", "config", "files", "jsonio", "threads", "rows"},  # plain helpers, the row grammar
    {"physics"},
    {"viz"},  # drawing from arrays: imports nothing of the package beyond the row grammar
    {"world"},
    {"provenance", "policies"},
    {"data", "env"},  # the adapters embed the target's policy; datasets record the behaviour policies
    {"evaluation"},
    {"learn"},
    {"experiments"},
    {"cli"},
]


def _modules() -> dict[str, Path]:
    found = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found[name] = path
    return found


MODULES = _modules()


def _imports(name: str) -> set[str]:
    """Every covert_hunt module ``name`` imports, at the top or inside a function."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names]
        else:
            continue
        found |= {t for t in targets if t in MODULES and t != name}
    return found


GRAPH = {name: _imports(name) for name in MODULES}


def _layer(name: str) -> int:
    top = name.split(".")[1] if "." in name else "covert_hunt"
    for i, layer in enumerate(LAYERS):
        if top in layer:
            return i
    raise AssertionError(f"{name} is in no layer of tests/test_architecture.py: add its package there")


def test_every_module_sits_in_a_layer():
    for name in MODULES:
        _layer(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_point_down_the_layers(name):
    up = sorted(t for t in GRAPH[name] if _layer(t) > _layer(name))
    assert not up, f"{name} imports {up}, a layer above it"


def test_no_module_imports_itself_round_a_circle():
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(name):
        state[name] = 1
        path.append(name)
        for nxt in sorted(GRAPH[name]):
            if state.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(nxt):] + [nxt]))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[name] = 2

    for name in sorted(MODULES):
        if name not in state:
            visit(name)


def test_the_learner_wing_is_layered_too():
    """The loop and the protocol drive any learner; the registry lists them and run folders are
    read through it: neither the loop, the protocol nor a learner reaches back up to those."""
    above = {"covert_hunt.learn.registry", "covert_hunt.learn.runs"}
    below = ["covert_hunt.learn.loop", "covert_hunt.learn.protocol", "covert_hunt.learn.amadp",
             "covert_hunt.learn.madiff", "covert_hunt.learn.bc", "covert_hunt.learn.macql", "covert_hunt.learn.omar"]
    for name in below:
        assert not GRAPH[name] & above, f"{name} imports {sorted(GRAPH[name] & above)}"


def test_no_source_file_is_too_long_to_read_in_one_sitting():
    long = {str(p.relative_to(ROOT)): n for p in ROOT.rglob("*.py") if (n := len(p.read_text().splitlines())) > 450}
    assert not long, f"over 450 lines: {long}"

"""The package's import graph: no cycles, and every module imports only from its own layer or
the layers below it (docs/architecture.md). Imports inside functions count too."""
import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "sphnb"

# lowest first; a module may import from its own layer (without a cycle) and from those below
LAYERS = [
    {"options", "jit", "vec", "terms", "schema", "output", "references"},  # no numerics of a run
    {"physics"},  # one module per term, and the physics.* modules
    {"case"},  # the case-file loader
    {"features", "grid", "params", "state", "scene", "quantities"},  # what a run is made of
    {"loops", "scheme", "compose", "passes"},  # the pair passes
    {"integrate"},  # the time loop
    {"compiled", "diagnostics", "limits", "monitors", "probes"},  # around the time loop
    {"solver"},  # the run
    {"validation", "validation_runs", "gates", "plots", "sweep", "sweep_runner", "cli"},  # the tools
]


def modules():
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        out[".".join(p for p in parts if p != "__init__") or "sphnb"] = path
    return out


def import_graph():
    mods = modules()
    graph = {}
    for name, path in mods.items():
        package = name.split(".")[:-1] if not path.name == "__init__.py" else name.split(".")
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package[:len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
                deps |= {target} & set(mods)
                deps |= {f"{target}.{a.name}".lstrip(".") for a in node.names} & set(mods)
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                deps |= {n[len("sphnb."):] for n in names if n.startswith("sphnb.")} & set(mods)
        graph[name] = deps - {name}
    return graph


def layer(name):
    top = name.split(".")[0]
    for k, members in enumerate(LAYERS):
        if top in members:
            return k
    raise AssertionError(f"sphnb.{name} is in no layer of tests/test_architecture.py")


def test_every_module_is_in_a_layer():
    for name in modules():
        if name != "sphnb":
            layer(name)


def test_no_module_imports_from_a_layer_above_its_own():
    upward = [f"{a} -> {b}" for a, deps in import_graph().items() if a != "sphnb" for b in deps
              if layer(b) > layer(a)]
    assert not upward, upward


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    state = {}

    def visit(node, path):
        state[node] = "open"
        for dep in sorted(graph[node]):
            if state.get(dep) == "open":
                raise AssertionError("import cycle: " + " -> ".join(path[path.index(dep):] + [dep]))
            if dep not in state:
                visit(dep, path + [dep])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])

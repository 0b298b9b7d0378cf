"""The layers are folders, and they depend one way:

    core  <-  mavlink  <-  flight  <-  tools
                 ^
                 sim (apf_sim)

* ``apf_gcs/core``: pure code (the law, frames, missions, metrics, the vehicle
  models); it imports nothing of the project outside itself;
* ``apf_gcs/mavlink``: the protocol (the only code that imports pymavlink);
* ``sim/`` (installed as ``apf_sim``): the simulator, on the core and the
  protocol, never the controller;
* ``apf_gcs/flight``: the flight machine and its asyncio session;
* ``apf_gcs/tools``: the commands.

``apf_gcs/testing`` (the suite's and the benchmarks' helpers) may use any of
them. Every import counts, those inside functions too (annotations under
``TYPE_CHECKING`` are not imports for the layers), and no module imports itself
back through others, not even for its annotations: a part sees the flight
machine through ``flight/ports.py``, never the machine itself.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LAYERS = {  # a folder, and the layers its modules may import
    "core": {"core"},
    "mavlink": {"core", "mavlink"},
    "sim": {"core", "mavlink", "sim"},
    "flight": {"core", "mavlink", "flight"},
    "tools": {"core", "mavlink", "flight", "tools"},
    "testing": {"core", "mavlink", "flight", "tools", "testing", "sim"},
}
PYMAVLINK_HOME = "apf_gcs.mavlink.dialect"


def layer_of(module: str) -> str | None:
    """The layer of a dotted module name (None: not the project's, or a package's own __init__)."""
    parts = module.split(".")
    if parts[0] == "apf_sim":
        return "sim"
    if parts[0] == "apf_gcs" and len(parts) > 1:
        return parts[1] if parts[1] in LAYERS else None
    return None


def modules() -> dict[str, Path]:
    found = {}
    for path in (ROOT / "apf_gcs").rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("").parts
        found[".".join(rel[:-1] if rel[-1] == "__init__" else rel)] = path
    for path in (ROOT / "sim").rglob("*.py"):
        rel = ("apf_sim",) + path.relative_to(ROOT / "sim").with_suffix("").parts
        found[".".join(rel[:-1] if rel[-1] == "__init__" else rel)] = path
    return found


def _nodes(tree: ast.AST, typing: bool):
    """Every node, but those under ``if TYPE_CHECKING:`` unless ``typing`` (annotations only, never imported at
    run time)."""
    for node in ast.iter_child_nodes(tree):
        if (not typing and isinstance(node, ast.If) and isinstance(node.test, ast.Name)
                and node.test.id == "TYPE_CHECKING"):
            continue
        yield node
        yield from _nodes(node, typing)


def imports(name: str, path: Path, typing: bool = False) -> set[str]:
    """Every module ``name`` imports at run time (and for its annotations too, if ``typing``), as dotted names
    (relative ones resolved)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _nodes(ast.parse(path.read_text(encoding="utf-8")), typing):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}  # from pkg import module
    return out


def project_imports(typing: bool = False) -> dict[str, set[str]]:
    known = modules()
    return {name: {m for m in imports(name, path, typing) if m in known and m != name}
            for name, path in known.items()}


def test_that_every_layer_imports_only_the_layers_below_it():
    assert {layer_of(m) for m in modules()} >= set(LAYERS)
    for name, deps in project_imports().items():
        layer = layer_of(name)
        if layer is None:
            continue
        for dep in deps:
            dl = layer_of(dep)
            assert dl is None or dl in LAYERS[layer], f"{name} ({layer}) imports {dep} ({dl})"


def test_that_the_simulator_and_the_controller_do_not_import_each_other():
    for name, deps in project_imports().items():
        if layer_of(name) == "sim":
            assert not {d for d in deps if layer_of(d) in ("flight", "tools")}, name
        if layer_of(name) in ("core", "mavlink", "flight", "tools"):
            assert not {d for d in deps if layer_of(d) == "sim"}, name


def test_that_only_the_dialect_module_imports_pymavlink():
    for name, path in modules().items():
        if name == PYMAVLINK_HOME:
            continue
        assert not any(m == "pymavlink" or m.startswith("pymavlink.") for m in imports(name, path)), name


def test_that_no_module_imports_itself_back_not_even_for_its_annotations():
    graph = project_imports(typing=True)
    state: dict[str, int] = {}

    def visit(mod: str, path: list[str]) -> None:
        state[mod] = 1
        for dep in graph.get(mod, ()):
            if dep in ("apf_gcs", "apf_sim") or dep == mod.rpartition(".")[0]:
                continue  # a package's __init__, not a module cycle
            assert state.get(dep) != 1, " -> ".join(path + [dep])
            if dep not in state:
                visit(dep, path + [dep])
        state[mod] = 2

    for mod in graph:
        if mod not in state:
            visit(mod, [mod])


MAX_MODULE_LINES, MAX_CLASS_LINES = 500, 300


def test_that_modules_and_classes_stay_small_enough_to_hold_in_ones_head():
    for name, path in modules().items():
        text = path.read_text(encoding="utf-8")
        assert len(text.splitlines()) <= MAX_MODULE_LINES, f"{name}: {len(text.splitlines())} lines"
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                lines = node.end_lineno - node.lineno + 1
                assert lines <= MAX_CLASS_LINES, f"{name}.{node.name}: {lines} lines"


def test_that_no_two_test_files_share_a_name_across_the_tiers():
    # the tiers are folders without __init__.py, so pytest imports each file by its base name: two of
    # one name stop the whole run at collection (tests/contract/x.py and tests/loopback/x.py)
    seen: dict[str, Path] = {}
    for path in sorted((ROOT / "tests").glob("*/test_*.py")):
        assert path.name not in seen, f"{path.relative_to(ROOT)} and {seen[path.name].relative_to(ROOT)}"
        seen[path.name] = path

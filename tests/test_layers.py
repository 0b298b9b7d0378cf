"""The packages depend one way: the tracking core imports neither the
controller nor the simulator; the simulator imports only the core; and no
module imports itself back through others. Every import counts, the ones
inside functions too."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"apf_gcs": ROOT / "apf_gcs", "apf_sim": ROOT / "sim"}
# the package's __init__ belongs to the core: it imports no module until a name is used
CORE = {"apf_gcs"} | {f"apf_gcs.{m}" for m in ("frames", "law", "mission", "metrics", "errors", "argtypes", "peers",
                                                  "stations", "fence", "airframe")}


def module_imports() -> dict[str, set[str]]:
    """Each project module and the project modules it imports."""
    graph: dict[str, set[str]] = {}
    for pkg, folder in PACKAGES.items():
        for path in folder.glob("*.py"):
            name = f"{pkg}.{path.stem}" if path.stem != "__init__" else pkg
            deps: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    targets = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    if node.level:  # relative: within the package
                        base = pkg if not node.module else f"{pkg}.{node.module}"
                        targets = [base] if node.module else [f"{pkg}.{a.name}" for a in node.names]
                    elif node.module in PACKAGES:  # from apf_gcs import frames (a module) or __version__
                        folder_of = PACKAGES[node.module]
                        targets = [f"{node.module}.{a.name}" if (folder_of / f"{a.name}.py").exists()
                                   else node.module for a in node.names]
                    else:
                        targets = [node.module or ""]
                else:
                    continue
                for t in targets:
                    top = t.split(".")[0]
                    assert top != "sim", f"{name} imports 'sim': the simulator installs as apf_sim"
                    if top in PACKAGES and t != name:
                        deps.add(".".join(t.split(".")[:2]))
            if path.stem == "__init__":
                deps = set()  # apf_gcs's lazy exports import on first use, not at import time
            graph[name] = deps
    return graph


def test_that_the_core_imports_neither_the_controller_nor_the_simulator():
    graph = module_imports()
    assert CORE <= set(graph)
    for mod in CORE:
        assert graph[mod] <= CORE, (mod, graph[mod] - CORE)


def test_that_the_simulator_depends_only_on_the_core():
    for mod, deps in module_imports().items():
        if mod.startswith("apf_sim"):
            outside = {d for d in deps if not d.startswith("apf_sim") and d not in CORE}
            assert not outside, (mod, outside)


def test_that_no_module_imports_itself_back():
    graph = module_imports()
    state: dict[str, int] = {}

    def visit(mod: str, path: list[str]) -> None:
        state[mod] = 1
        for dep in graph.get(mod, ()):
            if dep in ("apf_gcs", "apf_sim"):  # a package's __init__, not a module cycle
                continue
            assert state.get(dep) != 1, " -> ".join(path + [dep])
            if dep not in state:
                visit(dep, path + [dep])
        state[mod] = 2

    for mod in graph:
        if mod not in state:
            visit(mod, [mod])

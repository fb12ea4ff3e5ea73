"""The package's structure: the import graph of python/sprl is a DAG with no
function-level imports of sprl modules (cli.py excepted, for start-up time),
no pyplot state, and one version."""
import ast
import subprocess
import sys
from pathlib import Path

import sprl
from sprl import _core

PKG = Path(sprl.__file__).parent


def sprl_imports(tree: ast.AST, module: str):
    """(imported sprl module, is_top_level) for each import in a module's AST."""
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names = [node.module] if node.module else [a.name for a in node.names]
            for name in names:
                yield name.split(".")[0], id(node) in top
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sprl"):
            yield (node.module.split(".") + [""])[1], id(node) in top


def graph():
    edges, late = {}, []
    for path in PKG.glob("*.py"):
        mod = path.stem
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for dep, top_level in sprl_imports(tree, mod):
            if dep in ("_core", ""):
                continue
            edges.setdefault(mod, set()).add(dep)
            if not top_level:
                late.append((mod, dep))
    return edges, late


def test_import_graph_is_a_dag():
    edges, _ = graph()
    state = {}

    def visit(node, path):
        if state.get(node) == "done":
            return
        assert state.get(node) != "active", f"import cycle: {' -> '.join(path + [node])}"
        state[node] = "active"
        for dep in edges.get(node, ()):
            visit(dep, path + [node])
        state[node] = "done"

    for node in list(edges):
        visit(node, [])


def test_no_function_level_imports_of_sprl_modules():
    _, late = graph()
    assert [x for x in late if x[0] != "cli"] == []


def test_no_pyplot_state_and_no_backend_switch():
    for path in PKG.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                assert not any("pyplot" in a.name for a in node.names), path.name
            elif isinstance(node, ast.ImportFrom):
                assert "pyplot" not in (node.module or "") and not any(a.name == "pyplot" for a in node.names), path.name
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use":
                assert not (isinstance(node.func.value, ast.Name) and node.func.value.id == "matplotlib"), path.name
    # A reproduction leaves the user's backend alone and never imports pyplot.
    code = ("import matplotlib, sys, tempfile, sprl; matplotlib.use('svg'); "
            "sprl.reproduce(tempfile.mkdtemp(), epsilons=(0.5,), sweep=(0.5, 0.25)); "
            "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["svg", "False"]


def test_one_version():
    assert sprl.__version__ == _core.VERSION


def test_core_constants_are_the_ones_python_uses():
    assert _core.unknowns(3, 2) == 3 * 4 // 2 + 6
    assert _core.LAYER_CUTOFF == 36.0


def test_every_public_name_is_defined():
    for name in sprl.__all__:
        assert hasattr(sprl, name), name


def test_core_stub_matches_the_compiled_module():
    """Every public name of ``sprl._core`` and of its classes is in ``_core.pyi``, and nothing more."""
    import ast
    import inspect

    from sprl import _core

    tree = ast.parse((PKG / "_core.pyi").read_text(encoding="utf-8"))
    stub: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            members = set()
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AnnAssign)):
                    name = item.name if isinstance(item, ast.FunctionDef) else item.target.id
                    if not name.startswith("_"):
                        members.add(name)
            stub[node.name] = members
        elif isinstance(node, ast.FunctionDef):
            stub[node.name] = set()
        elif isinstance(node, ast.AnnAssign) and node.target.id.isupper() and node.target.id not in ("F64",):
            stub[node.target.id] = set()
    runtime = {}
    for name in dir(_core):
        if name.startswith("_"):
            continue
        obj = getattr(_core, name)
        runtime[name] = {m for m in dir(obj) if not m.startswith("_")} if inspect.isclass(obj) else set()
    assert sorted(runtime) == sorted(stub)
    for name, members in runtime.items():
        assert members == stub[name], (name, members ^ stub[name])

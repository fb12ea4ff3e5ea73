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


def modules():
    """Every module of the package as (dotted name below sprl, path): subpackages too."""
    for path in sorted(PKG.rglob("*.py")):
        parts = list(path.relative_to(PKG).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def sprl_imports(tree: ast.AST, module: str, is_package: bool):
    """(imported sprl module, is_top_level) for each import in a module's AST, relative imports resolved."""
    top = set(map(id, tree.body))
    here = module.split(".") if module else []
    base = here if is_package else here[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level >= 1:
            anchor = base[: len(base) - (node.level - 1)]
            if node.module:
                targets = [".".join(anchor + node.module.split("."))]
            else:
                targets = [".".join(anchor + [a.name]) for a in node.names]
            for target in targets:
                yield target, id(node) in top
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("sprl"):
            yield ".".join(node.module.split(".")[1:]), id(node) in top


def graph():
    known = {name for name, _ in modules()}
    edges, late = {}, []
    for mod, path in modules():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for dep, top_level in sprl_imports(tree, mod, path.name == "__init__.py"):
            # `from . import x` of a module, or of a name defined in a package's __init__
            while dep and dep not in known:
                dep = dep.rpartition(".")[0]
            if dep in ("_core", "") or dep == mod:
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
    for _, path in modules():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                assert not any("pyplot" in a.name for a in node.names), path.name
            elif isinstance(node, ast.ImportFrom):
                assert "pyplot" not in (node.module or "") and not any(a.name == "pyplot" for a in node.names), (
                    path.name
                )
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use":
                assert not (isinstance(node.func.value, ast.Name) and node.func.value.id == "matplotlib"), path.name
    # A reproduction leaves the user's backend alone and never imports pyplot.
    code = (
        "import matplotlib, sys, tempfile, sprl; matplotlib.use('svg'); "
        "sprl.reproduce(tempfile.mkdtemp(), epsilons=(0.5,), sweep=(0.5, 0.25)); "
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["svg", "False"]


def test_one_version():
    assert sprl.__version__ == _core.VERSION


def test_core_constants_are_the_ones_python_uses():
    assert _core.unknowns(3, 2) == 3 * 4 // 2 + 6
    assert _core.LAYER_CUTOFF == 36.0


def test_no_python_copy_of_a_core_constant():
    # Issue 23: a constant the core exports (MAX_SINES, RHO_STEP, ...) is read from sprl._core, never assigned
    # again in Python, where a second copy could drift from the first.
    # (sprl.FORMS maps the core's form names to Form objects: its keys are the core's list, in its order.)
    assert tuple(sprl.FORMS) == tuple(_core.FORMS)
    core_names = {n for n in dir(_core) if n.isupper()} - {"FORMS"}
    for mod, path in modules():
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            targets = (
                node.targets
                if isinstance(node, ast.Assign)
                else [node.target]
                if isinstance(node, ast.AnnAssign)
                else []
            )
            for t in targets:
                if isinstance(t, ast.Name) and t.id in core_names:
                    assert isinstance(node.value, ast.Attribute) and getattr(node.value.value, "id", "") == "_core", (
                        mod,
                        t.id,
                    )


def test_one_set_of_learning_defaults():
    # Issue 23: LearningOptions.rank_rtol defaulted to 1e-12 while the core's default was 1e-6. The learning
    # policy's defaults are the core's: Python's options start from them.
    core, py = _core.LearnOptions(), sprl.LearningOptions()
    for name in ("tol", "max_iter", "rank_rtol", "max_error", "row_margin", "gain", "drift"):
        assert getattr(py, name) == getattr(core, name), name
    assert py.learn_options().max_window is None and py.learn_options().window is None


def test_every_public_name_is_defined():
    for name in sprl.__all__:
        assert hasattr(sprl, name), name


def test_core_stub_matches_the_compiled_module():
    """``_core.pyi`` against the compiled module by mypy's stubtest: every name, signature (keyword-only
    options included) and constructor (pyo3's ``__new__``); the allowlist names what pyo3 adds itself."""
    allow = Path(__file__).resolve().parents[1] / ".ci" / "stubtest-allowlist.txt"
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "sprl._core", "--allowlist", str(allow)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]

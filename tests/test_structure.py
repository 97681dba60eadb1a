"""The package's structure, read from its source (an AST walk): no import cycles, the layers'
one-way data flow, no solver probed for what it is, no private member used across modules.

Imports are counted where they are written, function-level ones included; an import under
``if TYPE_CHECKING:`` is for annotations only and creates no dependency at run time, so it is left
out. Importing a submodule also runs its parent packages' ``__init__``; that implicit import is
not an edge (Python orders it, and the package ``warp_paper/__init__`` is the public API above
every layer).
"""

import ast
from functools import lru_cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"warp_paper": ROOT / "warp_paper", "warp_paper.kernels": ROOT / "kernels",
           "warp_paper.viewer": ROOT / "viewer"}

BASE = {"warp_paper.errors", "warp_paper.version", "warp_paper.settings", "warp_paper.geometry",
        "warp_paper.files", "warp_paper.model", "warp_paper.blas"}
"""The bottom layer: modules every layer may use (they import only each other)."""

LAYERS = [("mesh",), ("fem",), ("solvers", "fracture", "texture"), ("simulation",), ("viewer",), ("app",)]
"""The packages above the base, from the bottom: a module imports only from layers below its own
and from its own package (not from a sibling package of its layer)."""

ENTRY_POINTS = {"warp_paper", "warp_paper.__main__", "warp_paper.viewer.__main__"}
"""The public API and the programs: above every layer, imported by nothing."""

DISPLAY = ("moderngl", "glfw", "warp_paper.viewer")


def _module_name(path: Path) -> str:
    for prefix, folder in SOURCES.items():
        if folder in path.parents:
            parts = [p for p in path.relative_to(folder).with_suffix("").parts]
            name = ".".join([prefix, *parts])
            return name[: -len(".__init__")] if name.endswith(".__init__") else name
    raise ValueError(path)


@lru_cache(maxsize=None)
def _modules() -> dict:
    """module name -> (path, parsed tree, is a package)."""
    out = {}
    for folder in SOURCES.values():
        for path in folder.rglob("*.py"):
            out[_module_name(path)] = (path, ast.parse(path.read_text()), path.name == "__init__.py")
    return out


def _type_checking_nodes(tree) -> set:
    """The nodes under ``if TYPE_CHECKING:``."""
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            skipped.update(id(n) for child in node.body for n in ast.walk(child))
    return skipped


def _imports(name: str) -> set:
    """The modules ``name`` imports (absolute names; 'from pkg import sub' counts pkg.sub)."""
    modules = _modules()
    path, tree, is_package = modules[name]
    skipped = _type_checking_nodes(tree)
    found = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in modules else target)
    return found


def _ours(names) -> set:
    return {n for n in names if n in _modules()}


def _layer(name: str):
    """'base', 'kernels', an index into LAYERS, or 'entry'."""
    if name in ENTRY_POINTS:
        return "entry"
    if name in BASE:
        return "base"
    if name.startswith("warp_paper.kernels"):
        return "kernels"
    package = name.split(".")[1]
    return next(k for k, layer in enumerate(LAYERS) if package in layer)


def test_every_module_is_in_a_layer():
    for name in _modules():
        assert _layer(name) is not None, name


def test_no_module_imports_one_that_imports_it_back():
    graph = {name: _ours(_imports(name)) for name in _modules()}
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for name in sorted(graph):
        if name not in state:
            visit(name, [])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _allowed(importer: str, imported: str) -> bool:
    a, b = _layer(importer), _layer(imported)
    if a == "entry":
        return True
    if b == "entry":
        return False
    if a == "kernels":
        return b == "kernels" or imported == "warp_paper.errors"
    if a == "base":
        return b == "base"
    if b in ("base", "kernels"):
        return True
    same_package = importer.split(".")[1] == imported.split(".")[1]
    return b < a or same_package


def test_data_flows_one_way_through_the_layers():
    wrong = [(name, imported) for name in _modules() for imported in sorted(_ours(_imports(name)))
             if not _allowed(name, imported)]
    assert not wrong, "imports against the layers: " + ", ".join(f"{a} imports {b}" for a, b in wrong)


def test_the_core_never_imports_the_display():
    core = [name for name in _modules() if _layer(name) in ("base", "kernels", 0, 1, 2, 3)
            or _layer(name) == LAYERS.index(("simulation",))]
    wrong = [(name, imported) for name in core for imported in _imports(name)
             if imported.split(".")[0] in ("moderngl", "glfw") or imported.startswith("warp_paper.viewer")]
    assert not wrong, wrong
    for name in _modules():  # and the viewer never the application
        if _layer(name) == LAYERS.index(("viewer",)):
            assert not [i for i in _imports(name) if i.startswith("warp_paper.app")], name


def _python_files():
    for folder in ("warp_paper", "kernels", "viewer", "tests", "bench"):
        yield from (ROOT / folder).rglob("*.py")


def test_no_solver_is_probed_for_what_it_is():
    """The step and everything else use the solver interface: no hasattr/getattr on a solver."""
    wrong = []
    for path in _python_files():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("hasattr", "getattr") and node.args
                    and "solver" in ast.unparse(node.args[0]).lower()):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    assert not wrong, wrong


def _private_names(tree) -> set:
    """The private names a module defines: functions, classes, assignments and attributes it sets."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            names.add(node.attr)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
    return {n for n in names if n.startswith("_") and not n.startswith("__") and not _is_display_hook(n)}


def _is_display_hook(name: str) -> bool:
    """IPython's display protocol (``_repr_png_``, ``_repr_html_``): public by convention, as Jupyter
    calls it on any object."""
    return name.startswith("_repr_") and name.endswith("_")


@lru_cache(maxsize=None)
def _package_private_names() -> dict:
    """private name -> the package modules that define it."""
    out = {}
    for name, (path, tree, _) in _modules().items():
        for private in _private_names(tree):
            out.setdefault(private, set()).add(name)
    return out


def test_no_private_member_is_used_across_modules():
    defined = _package_private_names()
    wrong = []
    for path in _python_files():
        tree = ast.parse(path.read_text())
        own = _private_names(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                wrong += [f"{path.relative_to(ROOT)}:{node.lineno} imports {a.name}" for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__") and a.name in defined]
            elif (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                  and node.attr in defined and node.attr not in own):
                wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} {ast.unparse(node)}")
    assert not wrong, wrong


def _prose(path: Path) -> str:
    """The comments and docstrings of a source file (where it cites documents)."""
    import io
    import tokenize

    source = path.read_text()
    parts = [t.string for t in tokenize.generate_tokens(io.StringIO(source).readline) if t.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            parts.append(ast.get_docstring(node) or "")
    return "\n".join(parts)


def test_every_document_the_code_cites_is_in_the_repository():
    """Each Markdown file a comment or docstring names is a file of the repository (a path, or a file
    of bench/results/ named alone beside its folder; NAME stands for any), and each
    'docs/method.md section N' a section of it."""
    import re

    sections = set(re.findall(r"^## (\d+)\.", (ROOT / "docs" / "method.md").read_text(), re.M))
    missing = []
    for path in _python_files():
        text = _prose(path)
        for cited in set(re.findall(r"[\w./-]+\.md\b", text)) - {"NAME.md"}:
            if not (ROOT / cited).is_file() and not list(ROOT.glob(f"bench/results/**/{Path(cited).name}")):
                missing.append(f"{path.relative_to(ROOT)}: {cited}")
        for number in re.findall(r"docs/method\.md sections? (\d+)", text):
            if number not in sections:
                missing.append(f"{path.relative_to(ROOT)}: docs/method.md section {number}")
    assert not missing, missing


def _hashes(text: str) -> list:
    """Words that look like git commit hashes: 7 to 40 hex digits, letters and figures both."""
    import re

    return [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"[a-f]", w) and re.search(r"\d", w)]


def test_no_commit_hash_in_the_code_or_the_readme():
    """History (which commit measured what) lives in bench/results/README.md and the git log."""
    found = [f"{path.relative_to(ROOT)}: {h}" for path in _python_files() for h in _hashes(_prose(path))]
    found += [f"README.md: {h}" for h in _hashes((ROOT / "README.md").read_text())]
    assert not found, found


def test_every_package_is_installed():
    """pyproject.toml lists every package of the source folders (setuptools installs no other)."""
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    packages = {name for name, (_, _, is_package) in _modules().items() if is_package}
    assert packages == listed, (sorted(packages - listed), sorted(listed - packages))

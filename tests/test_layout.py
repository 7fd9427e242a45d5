"""The package's layout as docs/design.md §1 draws it, checked on the sources.

* ``pipeline/`` holds three modules (``__init__``, ``__main__``, ``run``) and its packages;
* imports go one way: ``core`` imports no other part of the package; ``nav`` only ``core``;
  ``archive`` and ``htmldoc`` only ``core`` and ``nav``; a stage (ingest, process, view,
  certificate, fleet, sim, noise) imports those shared parts and never another stage, except
  that the simulator writes the unit's wire format of ingest; only ``run.py``, ``cli/`` and
  ``batch/`` compose stages;
* no function outside a numba kernel is longer than 100 lines or takes more than 12 parameters
  (``self`` and ``cls`` not counted): a reader holds it in mind.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"
TOP_LEVEL_MODULES = {"__init__.py", "__main__.py", "run.py"}
STAGES = {"ingest", "process", "view", "certificate", "fleet", "sim", "noise"}
SHARED = {"core", "nav", "archive", "htmldoc"}
COMPOSERS = {"run", "cli", "batch", "__main__"}
MAY_IMPORT = {
    "__init__": {"core"},  # the package sets numba's cache before any kernel is defined
    "core": set(),
    "nav": {"core"},
    "archive": {"core", "nav"},
    "htmldoc": {"core"},
    **{stage: SHARED for stage in STAGES},
}
#: modules of one stage that another may import, and why
PUBLISHED = {
    ("sim", "pipeline.ingest.dumpformat"): "the simulator writes the unit's frames",
    ("sim", "pipeline.ingest.crc"): "the simulator writes the unit's frame checksum",
}
MAX_LINES = 100
MAX_PARAMETERS = 12


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _room(path: Path) -> str:
    parts = path.relative_to(PACKAGE).parts
    return parts[0] if len(parts) > 1 else path.stem


def _imported(tree: ast.AST) -> set[str]:
    """Every ``pipeline.<room>[.<module>]`` a module imports, at any depth."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
            if node.module.count(".") == 1:  # from pipeline.stage import module
                names += [f"{node.module}.{a.name}" for a in node.names]
            out |= {n for n in names if n.startswith("pipeline.")}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("pipeline.")}
    return out


def test_the_top_level_holds_three_modules_and_packages() -> None:
    files = {p.name for p in PACKAGE.iterdir() if p.suffix == ".py"}
    assert files == TOP_LEVEL_MODULES
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert packages == STAGES | SHARED | {"cli", "batch"}


def test_imports_go_one_way() -> None:
    wrong = []
    for path in _modules():
        room = _room(path)
        if room in COMPOSERS:
            continue
        for name in _imported(ast.parse(path.read_text())):
            target = name.split(".")[1]
            if target in (room, "__version__") or target in MAY_IMPORT[room]:
                continue
            if (room, name) not in PUBLISHED:
                wrong.append(f"{path.relative_to(PACKAGE.parent)} imports {name}")
    assert not wrong, "\n".join(sorted(set(wrong)))


def _is_numba_kernel(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any("njit" in ast.unparse(d) or "numba" in ast.unparse(d) for d in node.decorator_list)


def _parameters(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = node.args
    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
    return len([n for n in names if n not in ("self", "cls")])


def test_functions_fit_on_a_screen() -> None:
    long = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            if _is_numba_kernel(node):
                continue
            lines = node.end_lineno - node.lineno + 1
            params = _parameters(node)
            if lines > MAX_LINES or params > MAX_PARAMETERS:
                where = f"{path.relative_to(PACKAGE.parent)}:{node.lineno} {node.name}"
                long.append(f"{where}: {lines} lines, {params} parameters")
    assert not long, "\n".join(long)


def _drawn_tree() -> dict[str, set[str]]:
    """The words under each package of docs/design.md's "### Layout" tree (package -> words)."""
    text = (PACKAGE.parent / "docs" / "design.md").read_text(encoding="utf-8")
    block = text.split("### Layout", 1)[1].split("```", 2)[1]
    words: dict[str, set[str]] = {}
    room = ""
    for line in block.splitlines():
        head = line[2:].split(" ", 1)[0] if line.startswith("  ") and line[2:3] != " " else ""
        if head.endswith("/"):
            room = head.rstrip("/")
        elif head:
            room = ""
        if room:
            words.setdefault(room, set()).update(
                w.strip(",.:;()") for w in line.replace("/", " ").split())
    return words


def test_the_design_document_draws_every_module() -> None:
    # "docs/design.md §1 shows the tree as it is" (issue 28): every module of every package is
    # named under its package in the drawn tree, so a module added without its line fails here.
    drawn = _drawn_tree()
    missing = []
    for path in _modules():
        parts = path.relative_to(PACKAGE).parts
        if len(parts) < 2 or path.stem == "__init__":
            continue
        stem = path.stem if len(parts) == 2 else parts[1]  # archive/metadata/x.py: "metadata"
        if stem not in drawn.get(parts[0], set()):
            missing.append(str(path.relative_to(PACKAGE)))
    assert not missing, f"modules not drawn in docs/design.md §1: {missing}"

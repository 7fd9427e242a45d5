"""Every module the code imports is a declared, pinned dependency.

The check reads the sources, not the running interpreter: every ``import x`` / ``from x import``
(at any depth, so imports inside functions count) of ``pipeline/`` must come from a
distribution in ``[project] dependencies``; those of ``tests/`` and ``benchmarks/`` from the
runtime ones or the ``dev`` extra. Module -> distribution is the installed metadata's own map
(``importlib.metadata.packages_distributions``). Every declared distribution has an exact
``name==version`` pin in ``constraints.txt``, and the pins are sorted and unique.
"""

from __future__ import annotations

import ast
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _norm(name: str) -> str:
    """PEP 503 normalised distribution name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(requirement: str) -> str:
    return _norm(re.match(r"[A-Za-z0-9_.-]+", requirement).group())


def _declared() -> tuple[set[str], set[str]]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = {_requirement_name(r) for r in project["dependencies"]}
    dev = {_requirement_name(r) for r in project["optional-dependencies"]["dev"]}
    return runtime, dev


def _local_modules() -> set[str]:
    """Top-level names that are the repository's own (packages, scripts, test helpers)."""
    names = {p.stem for p in ROOT.rglob("*.py") if ".venv" not in p.parts}
    names |= {p.name for p in ROOT.iterdir() if p.is_dir()}
    names |= {p.name for p in (ROOT / "tests").iterdir() if p.is_dir()}  # tests/support
    return names


def _optional_imports(tree: ast.AST) -> set[int]:
    """ids of import nodes inside ``try: ... except ImportError`` (used only when present)."""
    optional = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
            isinstance(h.type, ast.Name) and h.type.id in ("ImportError", "ModuleNotFoundError")
            for h in node.handlers
        ):
            optional |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return optional


def _imported_top_levels(folder: Path) -> dict[str, list[str]]:
    """top-level module name -> the files importing it (absolute imports only, optional ones
    guarded by ``except ImportError`` left out)."""
    found: dict[str, list[str]] = {}
    for path in sorted(folder.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        optional = _optional_imports(tree)
        for node in ast.walk(tree):
            if id(node) in optional:
                continue
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], []).append(str(path.relative_to(ROOT)))
    return found


def _third_party(folder: Path) -> dict[str, set[str]]:
    """distribution -> the files importing one of its modules, for imports outside the
    standard library and the repository."""
    local = _local_modules()
    dist_of = md.packages_distributions()
    out: dict[str, set[str]] = {}
    for module, files in _imported_top_levels(folder).items():
        if module in sys.stdlib_module_names or module in local or module == "__future__":
            continue
        dists = dist_of.get(module)
        assert dists, f"{module} (imported by {files[0]}) is not provided by any installed package"
        for dist in dists:
            out.setdefault(_norm(dist), set()).update(files)
    return out


def test_runtime_imports_are_runtime_dependencies():
    runtime, _dev = _declared()
    used = _third_party(ROOT / "pipeline")
    missing = {d: sorted(f)[:3] for d, f in used.items() if d not in runtime}
    assert not missing, f"imported by pipeline/ but not in [project] dependencies: {missing}"
    # the known ones that used to come in only as other packages' dependencies
    assert {"rich", "zstandard", "lz4"} <= set(used)


def test_test_and_benchmark_imports_are_declared():
    runtime, dev = _declared()
    for folder in ("tests", "benchmarks"):
        used = _third_party(ROOT / folder)
        missing = {d: sorted(f)[:3] for d, f in used.items() if d not in runtime | dev}
        assert not missing, f"imported by {folder}/ but declared nowhere: {missing}"


def test_declared_dependencies_are_not_stale():
    """A runtime dependency nothing in pipeline/ imports (directly) is declared for nothing."""
    runtime, _dev = _declared()
    used = set(_third_party(ROOT / "pipeline"))
    assert runtime <= used, f"declared but never imported by pipeline/: {sorted(runtime - used)}"


def test_every_declared_dependency_is_pinned():
    lines = [
        line.strip()
        for line in (ROOT / "constraints.txt").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    pins = {}
    for line in lines:
        m = re.fullmatch(r"([A-Za-z0-9_.-]+)==([A-Za-z0-9_.+!-]+)", line)
        assert m, f"constraints.txt: {line!r} is not an exact name==version pin"
        assert _norm(m.group(1)) == m.group(1), f"constraints.txt: write {line!r} normalised"
        pins[m.group(1)] = m.group(2)
    assert lines == sorted(lines), "constraints.txt: keep the pins sorted"
    assert len(pins) == len(lines), "constraints.txt: a package is pinned twice"
    runtime, dev = _declared()
    unpinned = sorted((runtime | dev) - set(pins))
    assert not unpinned, f"declared in pyproject.toml but not pinned in constraints.txt: {unpinned}"
    for name, version in pins.items():
        try:
            installed = md.version(name)
        except md.PackageNotFoundError:
            continue  # pinned for another platform or python; not ours to install here
        assert installed == version, f"{name}: pinned {version}, .venv has {installed}"

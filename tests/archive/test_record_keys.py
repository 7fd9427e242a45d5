"""Each fact in one home, for the archive's metadata: no module of the package outside
``pipeline/archive/metadata/`` reads a record by spelling its key.

The keys come from the records' own tables and writers
(:func:`pipeline.archive.metadata.keys.record_keys`). A module is checked when it handles
records (it imports :mod:`pipeline.archive.metadata`, names a record, or reads or writes an
archive's metadata); in it, no string literal may be a compound key (with "_" or ".": a
one-word key such as ``notes`` is a word other code uses too) that indexes a map (``m["k"]``,
``m.get("k")``, ``"k" in m``), and none may begin a dotted key (``f"window.{method}"``). The
same names as keys of a ``--json`` summary or columns of the fleet table are those outputs'
own and are not reads. The ``session`` record is the :class:`pipeline.core.session.Session`
value object, read through it: its keys are the Session's fields, whose names are also the
option and error field names, and are not checked here.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from pathlib import Path

import pipeline
from pipeline.archive.metadata.keys import record_keys
from pipeline.archive.metadata.processing import DOTTED_PREFIXES
from pipeline.core.vocabulary import INGEST_RECORD, PROCESSING_RECORD, SESSION_RECORD, IngestCounter

PACKAGE = Path(pipeline.__file__).parent
HOME = PACKAGE / "archive" / "metadata"
#: Each record's home besides HOME: the ingest counters are a vocabulary's enum.
OWN_HOME = {INGEST_RECORD: Path(str(sys.modules[IngestCounter.__module__].__file__))}
#: Names that mark a module handling records: a record's name, reading or writing metadata.
RECORD_CALLS = {"metadata", "add_metadata", "gyro_bias_record"}


def _handles_records(tree: ast.AST) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                "pipeline.archive.metadata"):
            return True
        name = (node.id if isinstance(node, ast.Name)
                else node.attr if isinstance(node, ast.Attribute) else "")
        if name.endswith("_RECORD") or name.endswith("_RECORD_PREFIX") or name in RECORD_CALLS:
            return True
    return False


def _docstrings(tree: ast.AST) -> set[int]:
    """The ids of the docstring constants of a module, its classes and functions."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            first = node.body[0] if node.body else None
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def _text(node: ast.AST | None) -> str | None:
    """A literal's text, or the leading literal part of an f-string."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values:
        return _text(node.values[0])
    return None


def _index_literals(tree: ast.AST) -> Iterator[tuple[int, str]]:
    """(line, text) of the literals that index a map: ``m["k"]``, ``m.get("k")`` (also pop,
    setdefault), ``"k" in m``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript):
            index: ast.AST | None = node.slice
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("get", "pop", "setdefault") and node.args):
            index = node.args[0]
        elif isinstance(node, ast.Compare) and isinstance(node.ops[0], ast.In | ast.NotIn):
            index = node.left
        else:
            continue
        if (text := _text(index)) is not None:
            yield node.lineno, text


def _checked_keys() -> tuple[dict[str, set[str]], dict[str, str]]:
    """key -> records of every compound key but the session's, and prefix -> record of the
    dotted keys."""
    tables = record_keys()
    session = set(tables.pop(SESSION_RECORD))
    keys: dict[str, set[str]] = {}
    for name, table in tables.items():
        for k in table:
            if ("_" in k or "." in k) and k not in session:
                keys.setdefault(k, set()).add(name)
    prefixes = {f"{p}.": PROCESSING_RECORD for p in DOTTED_PREFIXES}
    for k, names in keys.items():
        if "." in k:
            prefixes.update({k.rsplit(".", 1)[0] + ".": n for n in names})
    return keys, prefixes


def spelled(tree: ast.AST, records: set[str]) -> list[tuple[int, str]]:
    """(line, literal) of ``tree``'s literals that read a key of one of ``records`` by its
    name, or begin one of their dotted keys (docstrings left out)."""
    keys, prefixes = _checked_keys()
    docstrings = _docstrings(tree)
    starts = {(node.lineno, node.value) for node in ast.walk(tree)
              if isinstance(node, ast.Constant) and isinstance(node.value, str)
              and id(node) not in docstrings
              and any(node.value.startswith(p) and prefixes[p] in records for p in prefixes)}
    reads = {(line, text) for line, text in _index_literals(tree)
             if keys.get(text, set()) & records}
    return sorted(starts | reads)


def test_no_module_outside_the_records_home_reads_a_record_by_its_keys() -> None:
    names = set(record_keys()) - {SESSION_RECORD}
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        if HOME in path.parents or not _handles_records(tree):
            continue
        records = {n for n in names if OWN_HOME.get(n) != path}
        offenders += [f"{path.relative_to(PACKAGE.parent)}:{line}: {text!r}"
                      for line, text in spelled(tree, records)]
    assert offenders == [], "\n".join(offenders)


def test_the_check_finds_a_spelled_key() -> None:
    tree = ast.parse('"""window_start_s in a docstring is prose."""\n'
                     'a = meta["window_start_s"]\n'
                     'b = f"effective_gyro_bias_dph.{axis}"\n'
                     'c = "window." + method\n'
                     'd = "window"\n'
                     'e = {"window_start_s": 1.0}\n'
                     'f = record.get("verify_record", "?")\n')
    assert spelled(tree, set(record_keys())) == [
        (2, "window_start_s"), (3, "effective_gyro_bias_dph."), (4, "window."),
        (7, "verify_record")]
    assert _handles_records(ast.parse("m = reader.metadata()"))
    assert not _handles_records(ast.parse("m = {'window_start_s': 1.0}"))

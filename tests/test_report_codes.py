"""The report-code registry: every code the package emits is declared once in
mm3d2x/codes.py, with the severity it is emitted with, and documented."""

from __future__ import annotations

import ast
import importlib
import re

import pytest
from conftest import ROOT

from mm3d2x import codes
from mm3d2x.report import MM3DError, Report

PACKAGE = ROOT / "mm3d2x"
SEVERITY_OF_METHOD = {"warn": "warning", "info": "info", "error": "error"}


def _is_message(node: ast.expr) -> bool:
    """A literal with a space is a message (an exception builder's), not a code."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return " " in node.value
    if isinstance(node, ast.JoinedStr):
        return any(isinstance(v, ast.Constant) and " " in str(v.value) for v in node.values)
    return False


def _emit_sites() -> tuple[list[tuple[str, str, str]], list[str]]:
    """(place, code, severity) of every literal emit in the package, and the places
    that pass something other than a declared literal."""
    sites: list[tuple[str, str, str]] = []
    bad: list[str] = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        wrappers = {id(call) for fn in ast.walk(tree) if isinstance(fn, ast.FunctionDef)
                    and fn.name in (*SEVERITY_OF_METHOD, "add")
                    for call in ast.walk(fn) if isinstance(call, ast.Call)}
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                continue
            method, args = node.func.attr, node.args
            if method == "add" and len(args) >= 3 and isinstance(args[0], ast.Constant) \
                    and args[0].value in SEVERITY_OF_METHOD.values():
                severity, code_arg = str(args[0].value), args[1]
            elif method in SEVERITY_OF_METHOD and args:
                severity, code_arg = SEVERITY_OF_METHOD[method], args[0]
            else:
                continue
            place = f"{path.relative_to(ROOT)}:{node.lineno}"
            if _is_message(code_arg):
                continue
            if isinstance(code_arg, ast.Constant) and isinstance(code_arg.value, str):
                sites.append((place, code_arg.value, severity))
            elif isinstance(code_arg, ast.Name) and code_arg.id == "code" and id(node) in wrappers:
                continue  # a pass-through wrapper (MM3D reader / writer contexts)
            else:
                bad.append(f"{place}: {ast.unparse(code_arg)}")
    return sites, bad


def _failure_sites() -> tuple[list[tuple[str, str]], list[str]]:
    """(place, code) of every failure code the package names: a ``code = "..."`` class
    attribute (the MM3DError family) or a literal first argument of ``failure(...)``
    (the batch's records); and the ``failure(...)`` calls passing something else than
    a literal or a pass-through parameter named ``code``."""
    sites: list[tuple[str, str]] = []
    bad: list[str] = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            place = f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}"
            if isinstance(node, ast.ClassDef):
                for stmt in node.body:
                    if isinstance(stmt, ast.Assign) and any(
                            isinstance(t, ast.Name) and t.id == "code" for t in stmt.targets):
                        value = stmt.value
                        if isinstance(value, ast.Constant) and isinstance(value.value, str):
                            sites.append((place, value.value))
                        else:
                            bad.append(f"{place}: {ast.unparse(value)}")
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id == "failure" and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    sites.append((place, arg.value))
                elif isinstance(arg, ast.Call) and isinstance(arg.func, ast.Name) \
                        and arg.func.id == "exception_code":
                    continue  # the exception's own class attribute, checked above
                elif not (isinstance(arg, ast.Name) and arg.id == "code"):
                    bad.append(f"{place}: {ast.unparse(arg)}")
    return sites, bad


def _error_classes() -> list[type[MM3DError]]:
    """Every MM3DError subclass the package defines (its modules imported)."""
    for path in sorted(PACKAGE.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        if re.search(r"^class \w+\(\w*Error\)", source, re.MULTILINE):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            importlib.import_module(module.removesuffix(".__init__"))
    found: list[type[MM3DError]] = []
    todo: list[type[MM3DError]] = [MM3DError]
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo += [sub for sub in cls.__subclasses__() if sub.__module__.startswith("mm3d2x")]
    return found


def test_every_failure_code_is_declared_as_an_error() -> None:
    sites, bad = _failure_sites()
    assert not bad, "name a failure code as a string literal: " + ", ".join(bad)
    failure_codes = codes.failure_codes()
    assert len(sites) >= len(failure_codes)  # the scan sees the classes and the batch
    wrong = [f"{p}: {c}" for p, c in sites if c not in failure_codes]
    assert not wrong, "undeclared failure codes (declare them in mm3d2x/codes.py's " \
        f"{codes.FAILURE!r} area): " + ", ".join(wrong)
    assert {codes.REGISTRY[c].severity for c in failure_codes} == {"error"}
    # A failure code names why an input failed; it is never a report entry's code.
    emitted = {c for _, c, _ in _emit_sites()[0]}
    assert sorted(emitted & failure_codes) == []


def test_every_error_class_carries_a_declared_code() -> None:
    classes = _error_classes()
    names = {cls.__name__ for cls in classes}
    assert {"TruncatedError", "ImageError", "ChildTimeoutError", "StrictError"} <= names
    wrong = [f"{cls.__module__}.{cls.__name__}: {cls.code!r}" for cls in classes
             if cls.code not in codes.failure_codes()]
    assert not wrong, ", ".join(wrong)


def test_every_emitted_code_is_declared_with_its_severity() -> None:
    sites, bad = _emit_sites()
    assert len(sites) > 100  # the scan sees the package's emit calls
    assert not bad, "emit a code as a string literal declared in mm3d2x/codes.py: " + ", ".join(bad)
    undeclared = [f"{p}: {c}" for p, c, _ in sites if c not in codes.REGISTRY]
    assert not undeclared, "undeclared report codes (declare them in mm3d2x/codes.py): " \
        + ", ".join(undeclared)
    mismatched = [f"{p}: {c} emitted as {s}, declared {codes.REGISTRY[c].severity}"
                  for p, c, s in sites if codes.REGISTRY[c].severity != s]
    assert not mismatched, ", ".join(mismatched)


def test_every_declared_code_is_emitted() -> None:
    """A report code is emitted somewhere; a failure code is an error class's ``code``
    or a batch ``failure(...)``'s."""
    emitted = {c for _, c, _ in _emit_sites()[0]} | {c for _, c in _failure_sites()[0]}
    assert sorted(set(codes.REGISTRY) - emitted) == []


def test_one_spelling_and_earlier_spellings_unused() -> None:
    for name, code in codes.REGISTRY.items():
        assert codes.SPELLING.fullmatch(name) and code.name == name
        assert code.severity in ("error", "warning", "info")
        assert code.meaning and "\n" not in code.meaning
        # No format prefix: the same event is one code whichever format is read or written.
        assert not re.match(r"(gltf|usd|mm3d)-", name), name
    # An earlier spelling is retired, never the name of another code now.
    assert set(codes.renamed()) & set(codes.REGISTRY) == set()
    with pytest.raises(ValueError, match="declared twice"):
        codes._declare("test", ("texture-missing", "warning", "again"))
    with pytest.raises(ValueError, match="kebab"):
        codes._declare("test", ("Texture_Missing", "warning", "old spelling"))


def test_runtime_check_catches_an_undeclared_code(code_violations: list[str]) -> None:
    """The conftest check records (and fails the test on) an undeclared code or a
    wrong severity, whichever path emits it, while the report still records it."""
    report = Report()
    report.warn("no-such-code", "x")
    report.info("texture-missing", "x")
    report.warn("texture-missing", "x")
    assert report.codes() == ["no-such-code", "texture-missing", "texture-missing"]
    assert len(code_violations) == 2
    assert "no-such-code" in code_violations[0] and "info" in code_violations[1]
    code_violations.clear()


def test_docs_list_every_code() -> None:
    doc = ROOT / "docs" / "report-codes.md"
    assert doc.read_text(encoding="utf-8") == codes.markdown(), \
        "regenerate: .venv/bin/python -m mm3d2x.codes > docs/report-codes.md"
    for name in codes.REGISTRY:
        assert f"`{name}`" in doc.read_text(encoding="utf-8")


def test_readme_has_the_rename_table() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert codes.renames_markdown() in readme, \
        "paste codes.renames_markdown() into README.md's report-code section"

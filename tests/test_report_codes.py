"""The report-code registry: every code the package emits is declared once in
mm3d2x/codes.py, with the severity it is emitted with, and documented."""

from __future__ import annotations

import ast
import re

import pytest
from conftest import ROOT

from mm3d2x import codes
from mm3d2x.report import Report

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
    emitted = {c for _, c, _ in _emit_sites()[0]}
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

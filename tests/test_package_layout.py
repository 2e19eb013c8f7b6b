"""The package's layering rules, checked on its source: private names stay private, kernels stand alone."""
import ast
from importlib import import_module
from pathlib import Path

import pytest

import railmc

PACKAGE = Path(railmc.__file__).resolve().parent
SOURCES = sorted(PACKAGE.rglob("*.py"))


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def resolve(importer: str, is_package: bool, level: int, module: str | None) -> str:
    """The absolute module name of a (possibly relative) import."""
    if level == 0:
        return module or ""
    base = importer.split(".")
    base = base if is_package else base[:-1]
    base = base[:len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def private_imports(path: Path, me: str | None = None):
    """(line, text) of every import of another module's private name, and of private attribute use.

    me is the module's dotted name, by default the one its place in the package gives it.
    """
    tree = ast.parse(path.read_text(encoding="utf-8"))
    me = me or module_name(path)
    is_package = path.name == "__init__.py"
    aliases = {}  # local name -> railmc module it refers to
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = resolve(me, is_package, node.level, node.module)
            if not target.startswith("railmc"):
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__") and target != me:
                    found.append((node.lineno, f"from {target} import {alias.name}"))
                aliases[alias.asname or alias.name] = f"{target}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("railmc"):
                    aliases[alias.asname or alias.name.split(".")[0]] = alias.name if alias.asname else "railmc"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if node.attr.startswith("_") and not node.attr.startswith("__"):
                found.append((node.lineno, f"{node.value.id}.{node.attr}"))
    return found


def test_rule_checker_finds_private_imports(tmp_path):
    """A module read as if it stood in railmc/studies; it stands in the test's directory, the package is not written."""
    bad = tmp_path / "probe.py"
    bad.write_text("from .runner import _client_for\nfrom .. import simulation as s\nx = s._hidden\n", encoding="utf-8")
    found = [t for _, t in private_imports(bad, "railmc.studies.probe")]
    assert found == ["from railmc.studies.runner import _client_for", "s._hidden"]


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_module_imports_another_modules_private_name(path):
    assert private_imports(path) == []


TESTS = Path(__file__).resolve().parent
BENCHMARKS = TESTS.parent / "benchmarks"


@pytest.mark.parametrize("path", sorted(TESTS.rglob("*.py")) + sorted(BENCHMARKS.glob("*.py")),
                         ids=lambda p: p.name)
def test_tests_and_benchmarks_use_public_names(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = [f"line {n.lineno}: {a.name}" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
             and (n.module or "").startswith("railmc") for a in n.names if a.name.startswith("_")]
    found += [f"line {n.lineno}: .{n.attr}" for n in ast.walk(tree) if isinstance(n, ast.Attribute)
              and n.attr.startswith("_") and not n.attr.startswith("__") and isinstance(n.value, ast.Name)
              and n.value.id in ("railmc", "R", "A")]
    assert found == []


def test_kernels_import_nothing_else_of_railmc():
    for path in (PACKAGE / "kernels").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                target = resolve(module_name(path), path.name == "__init__.py", node.level, node.module)
                assert target.startswith("railmc.kernels"), f"{path.name} imports {target}"
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                assert not any((n or "").startswith("railmc") for n in names), f"{path.name} imports railmc"


def test_public_names_importable_and_grouped():
    stub = (PACKAGE / "__init__.pyi").read_text(encoding="utf-8")
    for name in railmc.__all__:
        assert getattr(railmc, name) is not None
        assert name in stub, f"{name} missing from __init__.pyi"
    for name in ("simulate", "infer", "run_study", "open_results", "VehicleParams", "StudyError", "StoreError"):
        assert name in railmc.__all__


def test_the_stub_declares_exactly_the_public_names():
    tree = ast.parse((PACKAGE / "__init__.pyi").read_text(encoding="utf-8"))
    stubbed = [(f"railmc.{node.module}", alias.asname or alias.name) for node in tree.body
               if isinstance(node, ast.ImportFrom) and node.module != "__future__" for alias in node.names]
    assert [name for _, name in stubbed] == railmc.__all__, "the stub's imports, in order, are railmc.__all__"
    for module, name in stubbed:
        assert getattr(import_module(module), name) is getattr(railmc, name), f"{name} of {module}"


def test_inference_does_not_import_the_simulation_nor_the_recordings():
    for path in (PACKAGE / "inference").rglob("*.py"):
        me = module_name(path)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                target = resolve(me, path.name == "__init__.py", node.level, node.module)
                names = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            assert "railmc.simulation" not in names, f"{path.name} imports railmc.simulation"
            assert not any(n == "railmc.recording" or n.startswith("railmc.recording.") for n in names), (
                f"{path.name} imports railmc.recording")

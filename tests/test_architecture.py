"""The layering of Fig. 1: nothing below the command line, the figures and the paper
reproduction imports them, and the compiled-kernel cache key leaves exactly them out."""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

import pytest

import evade
from evade._jit import TOP_LAYER, source_hash

PACKAGE = Path(evade.__file__).resolve().parent
TOP_MODULES = {Path(entry).stem for entry in TOP_LAYER}  # evade.<name>, the layer on top


def _module_parts(path: Path) -> list[str]:
    parts = ["evade", *path.relative_to(PACKAGE).with_suffix("").parts]
    return parts[:-1] if parts[-1] == "__init__" else parts


def _imported(path: Path) -> set[str]:
    """The evade modules (dotted names, and names imported from them) ``path`` imports."""
    package = _module_parts(path) if path.name == "__init__.py" else _module_parts(path)[:-1]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = base + (node.module.split(".") if node.module else [])
            else:
                module = (node.module or "").split(".")
            names.add(".".join(module))
            names.update(".".join([*module, alias.name]) for alias in node.names)
    return {name for name in names if name.startswith("evade.")}


def test_nothing_below_the_top_layer_imports_it():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if Path(path.relative_to(PACKAGE).parts[0]).stem in TOP_MODULES:
            continue  # (evade.bench is on top too, but holds kernels: it is checked)
        for name in _imported(path):
            if name.split(".")[1] in TOP_MODULES:
                offenders.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert offenders == []


def test_the_top_layer_holds_no_kernel():
    """The kernel cache key leaves the top layer out; that is safe only while no kernel
    is compiled there."""
    for entry in TOP_LAYER:
        target = PACKAGE / entry
        files = sorted(target.rglob("*.py")) if target.is_dir() else [target]
        assert files, entry
        for path in files:
            text = path.read_text(encoding="utf-8")
            assert "_jit import" not in text and "@kernel" not in text and "njit" not in text, \
                path.relative_to(PACKAGE)


@pytest.fixture
def package_copy(tmp_path):
    copy = tmp_path / "evade"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    return copy


def test_the_cache_key_follows_the_kernels_not_the_commands(package_copy):
    before = source_hash(package_copy)
    assert len(before) == 16 and before == source_hash(package_copy)
    for entry in ("cli/run.py", "plots/encounter.py", "reproduce.py", "__main__.py"):
        with (package_copy / entry).open("a", encoding="utf-8") as handle:
            handle.write("\n# an edit above every kernel\n")
    assert source_hash(package_copy) == before
    for entry in ("cost.py", "campaign/runner.py", "bench.py"):
        path = package_copy / entry
        original = path.read_bytes()
        path.write_bytes(original + b"\n# an edit below\n")
        assert source_hash(package_copy) != before, entry
        path.write_bytes(original)
    assert source_hash(package_copy) == before

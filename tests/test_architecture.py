"""The layering of docs/architecture.md, checked: the import-linter contracts (nothing outside
sarco_gui/gui imports Qt, the geometry core needs numpy and scipy only, the layers top to bottom,
the engine never imports the twins), and independent AST checks of the same rules."""

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "sarco_gui"
QT = ("PySide6", "shiboken6", "pyqtgraph", "PyQt5", "PyQt6", "OpenGL")


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):  # every import, module level or inside functions
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_import_linter_contracts_are_kept():
    exe = Path(sys.executable).with_name("lint-imports")
    r = subprocess.run([str(exe), "--no-cache"], cwd=PKG.parent, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout
    for name in ("Only sarco_gui.gui imports Qt", "The geometry core needs numpy and scipy only",
                 "Layers, top to bottom", "The engine talks to devices, never to their twins"):
        assert any(line.startswith(name) and line.endswith("KEPT")
                   for line in r.stdout.splitlines()), name


def _modules_importing(folder: str, prefix: str) -> list[str]:
    return [f"{f.relative_to(PKG)}: {m}" for f in (PKG / folder).rglob("*.py")
            for m in _imports(f) if m == prefix or m.startswith(prefix + ".")]


def test_store_never_imports_the_engine_nor_the_engine_the_twins():
    assert _modules_importing("store", "sarco_gui.engine") == []
    assert _modules_importing("engine", "sarco_gui.devices.sim") == []
    rec = [m for m in _imports(PKG / "records.py") if m.startswith("sarco_gui.")]
    assert rec == ["sarco_gui.vocabulary"]  # the bottom layer


def test_no_step_imports_the_engine():
    """Steps get a narrow context: neither the engine module nor a lazy import of it."""
    assert _modules_importing("engine/steps", "sarco_gui.engine.engine") == []


def test_no_qt_outside_gui_by_ast():
    """A second, independent check that also sees imports the linter might not resolve."""
    offenders = []
    for f in PKG.rglob("*.py"):
        if "gui" in f.relative_to(PKG).parts[:1]:
            continue
        offenders += [f"{f.relative_to(PKG)}: {m}" for m in _imports(f)
                      if m.split(".")[0] in QT]
    assert offenders == []


def test_core_imports_only_numpy_scipy_and_itself():
    allowed = {"numpy", "scipy", "sarco_gui", "__future__", "dataclasses", "functools",
               "collections", "typing", "math"}
    bad = [f"{f.name}: {m}" for f in (PKG / "core").rglob("*.py") for m in _imports(f)
           if m.split(".")[0] not in allowed
           or (m.startswith("sarco_gui.") and not m.startswith(("sarco_gui.core",
                                                                 "sarco_gui.errors")))]
    assert bad == []


def test_the_ast_check_would_catch_a_violation(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from PySide6.QtCore import QTimer\n")
    assert list(_imports(f)) == ["PySide6.QtCore"]


def test_ruff_lint_is_clean():
    exe = Path(sys.executable).with_name("ruff")
    r = subprocess.run([str(exe), "check", "sarco_gui", "tests", "benchmarks"], cwd=PKG.parent,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr

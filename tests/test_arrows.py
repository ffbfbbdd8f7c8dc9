"""The arrows between the packages point one way.

* ``server`` (the daemon) imports neither ``sim`` nor ``clients``;
* ``sim`` (simulated students, benchmarks) does not import ``clients``;
* ``server.teaching`` (the teachers, pure computation) imports nothing of the
  project outside ``server.teaching``.

Commands that need a package further out register through entry points
(``teachd.commands``, ``teachd.bench`` in pyproject.toml) instead of being
imported. Every ``import`` counts, module level or inside a function, relative
ones resolved against the file's package; so do ``importlib.import_module``
calls with a literal module name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("server", "sim", "clients")
PROJECT = (*PACKAGES, "benchmarks", "tests")


def _module_of(path: Path, root: Path = ROOT) -> tuple[str, bool]:
    """The dotted module name of ``path`` and whether it is a package's ``__init__``."""
    parts = path.relative_to(root).with_suffix("").parts
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute name of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".")
    drop = level - 1 if is_package else level
    if drop >= len(base):
        raise ValueError(f"relative import beyond the top package in {module}")
    return ".".join(base[: len(base) - drop] + ([name] if name else []))


def imports(path: Path, root: Path = ROOT) -> list[tuple[int, str, list[str]]]:
    """(line, source, absolute module names) of every import statement in the file, at any depth.

    ``from a.b import c`` names ``a.b`` and ``a.b.c`` (which may be a module:
    that way ``from sim import bench`` counts as importing ``sim.bench``).
    """
    module, is_package = _module_of(path, root)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str, list[str]]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.append((node.lineno, ast.unparse(node), [alias.name for alias in node.names]))
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_package, node.level, node.module)
            names = [f"{target}.{alias.name}" if target else alias.name
                     for alias in node.names if alias.name != "*"]
            found.append((node.lineno, ast.unparse(node), [target, *names] if target else names))
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str) and _is_import_module(node.func)):
            found.append((node.lineno, ast.unparse(node), [node.args[0].value]))
    return found


def _is_import_module(func: ast.expr) -> bool:
    return ((isinstance(func, ast.Attribute) and func.attr == "import_module")
            or (isinstance(func, ast.Name) and func.id == "import_module"))


def _within(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def forbidden(module: str, imported: str) -> str | None:
    """Why ``module`` may not import ``imported``; None when it may."""
    if (_within(module, "server.teaching") and any(_within(imported, p) for p in PROJECT)
            and not _within(imported, "server.teaching")):
        return "server.teaching imports only server.teaching of the project"
    if _within(module, "server"):
        for p in ("sim", "clients"):
            if _within(imported, p):
                return f"server never imports {p}"
    if _within(module, "sim") and _within(imported, "clients"):
        return "sim never imports clients"
    return None


def _files() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_there_are_files_to_check():
    files = _files()
    assert any(_module_of(p)[0].startswith("server.teaching") for p in files)
    assert {_module_of(p)[0].split(".")[0] for p in files} == set(PACKAGES)


def test_arrows_point_one_way():
    wrong = []
    for path in _files():
        module, _ = _module_of(path)
        for line, source, names in imports(path):
            why = next((w for w in (forbidden(module, name) for name in names) if w), None)
            if why:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {source} ({why})")
    assert not wrong, "imports against the arrows:\n" + "\n".join(wrong)


@pytest.mark.parametrize(("module", "source", "expected"), [
    ("server.api.app", "import sim.bench", "sim.bench"),
    ("server.api.app", "from clients.http import TeachdClient", "clients.http"),
    ("server.teaching.engine", "from ..store import models", "server.store"),
    ("server.teaching", "from . import teachers", "server.teaching.teachers"),
    ("sim.bench.figures", "def f():\n    from clients.sequence_student.driver import run_grid_via_http\n",
     "clients.sequence_student.driver"),
    ("sim.bench.cli", "import importlib\nimportlib.import_module('clients.bench')\n", "clients.bench"),
])
def test_the_checker_sees_imports(tmp_path, module, source, expected):
    parts = module.split(".")
    is_package = parts == ["server", "teaching"]
    if is_package:
        path = tmp_path.joinpath(*parts, "__init__.py")
    else:
        path = tmp_path.joinpath(*parts).with_suffix(".py")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(source)
    assert expected in [name for _, _, names in imports(path, tmp_path) for name in names]


@pytest.mark.parametrize(("module", "imported", "bad"), [
    ("server.api.app", "sim.bench", True),
    ("server.cli", "clients", True),
    ("sim.bench.figures", "clients.sequence_student.driver", True),
    ("server.teaching.engine", "server.store.models", True),
    ("server.teaching.engine", "sim.sequence", True),
    ("server.teaching.engine", "server.teaching.teachers", False),
    ("server.teaching.engine", "numpy", False),
    ("server.api.app", "server.store", False),
    ("sim.bench.figures", "server.teaching", False),
    ("clients.bench", "sim.bench.figures", False),
    ("server.simulation", "simplejson", False),
])
def test_the_rules(module, imported, bad):
    assert (forbidden(module, imported) is not None) == bad


MAX_LINES = 400  # issue 11: modules stay a few hundred lines


def test_no_module_of_the_daemon_is_over_400_lines():
    """``server`` is split by concern into modules of a few hundred lines; a module that grows past the bound
    is split (as ``planning.pomcp_kernels`` was, its filter moving to ``planning.belief_kernels``)."""
    long = {str(p.relative_to(ROOT)): n for p in sorted((ROOT / "server").rglob("*.py"))
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not long, long

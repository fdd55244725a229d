"""The library stands on its own: ``clutchjax`` imports nothing from the repository's
``optimize/`` studies, and the installed distribution ships no top-level ``optimize``
package (the studies are run from the repository root)."""

import importlib.metadata
import pkgutil
import subprocess
import sys
import tomllib
from fnmatch import fnmatchcase
from pathlib import Path

import clutchjax

ROOT = Path(__file__).resolve().parents[1]

IMPORT_ALL = """
import importlib, pkgutil, sys
import clutchjax, clutchjax.cli
names = sorted(m.name for m in pkgutil.walk_packages(clutchjax.__path__, "clutchjax."))  # every layer and its modules
for name in names:
    importlib.import_module(name)
for name in clutchjax.__all__:
    getattr(clutchjax, name)
bad = sorted(m for m in sys.modules if m == "optimize" or m.startswith("optimize."))
assert not bad, bad
print(len(names))
"""


def test_clutchjax_imports_nothing_from_optimize(tmp_path):
    """Every clutchjax module and every public name, imported in a fresh interpreter that
    could import ``optimize`` (the repository root on its path) but must not."""
    proc = subprocess.run([sys.executable, "-c", IMPORT_ALL], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert int(proc.stdout) == len(list(pkgutil.walk_packages(clutchjax.__path__, "clutchjax."))) > 60


def test_the_cli_reaches_optimize_and_calibrate_without_the_studies(tmp_path):
    """``clutchjax optimize --help`` and ``calibrate --help`` from a folder where the
    repository's optimize/ cannot be found."""
    for command in ("optimize", "calibrate"):
        code = f"import sys; sys.argv = ['clutchjax', '{command}', '--help']; from clutchjax.cli import run; run()"
        proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0 and "--out" in proc.stdout, proc.stderr[-3000:]
        assert not any(m.startswith("optimize") for m in proc.stderr.split()), proc.stderr


def test_the_distribution_ships_no_top_level_optimize():
    """The packaging configuration installs clutchjax and its subpackages only, with its data;
    and the installed distribution records no file of a top-level optimize package."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    include = config["packages"]["find"]["include"]
    # setuptools' package discovery matches dotted names against these patterns (fnmatch)
    assert any(fnmatchcase("clutchjax", pat) for pat in include) and any(fnmatchcase("clutchjax.data", pat) for pat in include)
    assert not any(fnmatchcase(name, pat) for name in ("optimize", "optimize.results") for pat in include), include
    assert set(config.get("package-data", {})) <= {"clutchjax"}
    assert "data/*" in config["package-data"]["clutchjax"]
    # what is installed: a .dist-info with its RECORD (a wheel's or an editable install's; the
    # .egg-info folder a build leaves in the source tree lists the sdist's sources instead)
    installed = [d for d in importlib.metadata.distributions(name="clutchjax") if d.read_text("RECORD") is not None]
    assert installed, "clutchjax is not installed (pip install -e .)"
    for dist in installed:
        assert "optimize" not in (dist.read_text("top_level.txt") or "").split()
        assert not [f for f in dist.files or [] if str(f).split("/")[0] == "optimize"]


def test_pytest_finds_optimize_from_the_repository_root():
    """tests import the studies from the repository root (pytest's ``pythonpath``)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert config["pythonpath"] == ["."]
    import optimize.calibrate

    assert Path(optimize.calibrate.__file__).resolve().parent == ROOT / "optimize"

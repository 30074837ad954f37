"""One-way layers (uhs_gym < filters < agents < uhs_lab), checked from the sources and by
import-linter."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import uhs_gym  # noqa: F401
from tests.support import ROOT

LAYERS = ["uhs_gym", "filters", "agents", "uhs_lab"]


def _imports(path: Path):
    """Every imported module of a file, with the names taken from it (function-local
    imports included): ``(line, module, names)``."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name, []
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.lineno, node.module, [a.name for a in node.names]


@pytest.mark.parametrize("package", LAYERS)
def test_no_module_imports_a_layer_above_its_own(package):
    above = LAYERS[LAYERS.index(package) + 1:]
    bad = [f"{p.relative_to(ROOT)}:{line} imports {mod}"
           for p in (ROOT / package).rglob("*.py") for line, mod, _ in _imports(p)
           if mod.split(".")[0] in above]
    assert not bad, bad


def test_no_module_imports_a_private_name_of_another_package():
    bad = []
    for package in LAYERS:
        for p in (ROOT / package).rglob("*.py"):
            for line, mod, names in _imports(p):
                top = mod.split(".")[0]
                if top not in LAYERS or top == package:
                    continue
                private = [n for n in names if n.startswith("_")]
                private += [part for part in mod.split(".") if part.startswith("_")]
                if private:
                    bad.append(f"{p.relative_to(ROOT)}:{line} {mod} {private}")
    assert not bad, bad


@pytest.mark.integration
@pytest.mark.skipif(shutil.which("lint-imports") is None,
                    reason="import-linter is not installed (the 'dev' extra)")
def test_import_linter_contract_holds_and_fails_on_an_upward_import(tmp_path):
    # the script found on PATH: in a venv over the system's packages it is not beside
    # sys.executable
    exe = shutil.which("lint-imports")

    def lint(root):
        return subprocess.run([exe, "--config", str(root / "pyproject.toml")],
                              cwd=root, capture_output=True, text=True, timeout=300,
                              env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin:"
                                   + f"{Path(exe).parent}:{Path(sys.executable).parent}"})

    for name in [*LAYERS, "pyproject.toml"]:
        src = ROOT / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / name)
    ok = lint(tmp_path)
    assert ok.returncode == 0 and "1 kept, 0 broken" in ok.stdout, ok.stdout + ok.stderr
    # the contract can fail: an import of the study layer inside a uhs_gym function
    geo = tmp_path / "uhs_gym" / "geometry.py"
    geo.write_text(geo.read_text() + "\n\ndef _upward():\n    import uhs_lab  # noqa\n")
    broken = lint(tmp_path)
    assert broken.returncode != 0 and "BROKEN" in broken.stdout
    assert "uhs_gym.geometry -> uhs_lab" in broken.stdout


@pytest.mark.integration
def test_uhs_gym_registers_only_the_env():
    code = ("import gymnasium as gym, uhs_gym; "
            "print(sorted(k for k in gym.registry if k.startswith('CarLikeSLAM')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "['CarLikeSLAM-v0']"
    code = ("import gymnasium as gym; env = gym.make('agents:CarLikeSLAM-Explore-v0'); "
            "print(type(env.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "CarLikeSLAMEnv"

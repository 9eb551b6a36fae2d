"""The layering as import contracts (pyproject.toml, [tool.importlinter]), checked with import-linter.

The repository keeps them, and each contract breaks when the import it forbids is added: the check runs
on a copy of the packages with one forbidden import written into it.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "services", "crane_controller", "platform_motion")
LINT = Path(sys.executable).with_name("lint-imports")


def lint(root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root))  # this copy's packages, not the installed checkout's
    return subprocess.run([str(LINT), str(root / "pyproject.toml"), "--no-cache", "--no-logo"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_repository_keeps_every_contract():
    done = lint(ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "Contracts: 5 kept, 0 broken." in done.stdout


@pytest.fixture(scope="module")
def copy(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("layout")
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


@pytest.mark.parametrize("module, line, broken", [
    ("crane_controller/kinematics.py", "import zenoh", "The pure cores import no middleware"),
    ("hil/plant/params.py", "import mcap", "The pure cores import no middleware"),
    ("hil/safety/command_rule.py", "import rerun", "The pure cores import no middleware"),
    ("hil/plant/model.py", "from crane_controller import cylinders", "The simulated rig computes its own geometry"),
    ("hil/review/metrics.py", "from services import _shell", "The testbed's library never imports a service"),
    ("hil/transport/keys.py", "from hil.session import run", "No import cycles among the siblings"),
    ("hil/sweep/run.py", "import distributed", "Only the sweep's engines talk to Dask"),
    ("hil/sweep/operability.py", "import mcap", "The pure cores import no middleware"),
])
def test_a_forbidden_import_breaks_its_contract(copy, module, line, broken):
    path = copy / module
    original = path.read_text()
    try:
        path.write_text(original + f"\n{line}  # added by the test\n")
        done = lint(copy)
    finally:
        path.write_text(original)
    assert done.returncode != 0, done.stdout[-2000:]
    assert f"{broken}" in done.stdout and "BROKEN" in done.stdout, done.stdout[-3000:]


def test_every_module_imports():
    """Each module of the packages imports on its own (a name moved or tidied away shows here, not in a service)."""
    import importlib

    failures = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            if path.name == "__main__.py" or "heave_hil_pb2" in path.name:
                continue
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            try:
                importlib.import_module(module)
            except Exception as exc:  # the test names every module that does not import, and why
                failures.append(f"{module}: {type(exc).__name__}: {exc}")
    assert not failures, "\n".join(failures)

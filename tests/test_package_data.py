"""An installed (non-editable) heave-hil finds its data files: the shipped scenarios, profiles, sweeps, the rig
file, the message contract, the MAVLink dialect and the vessel RAO tables are package data in pyproject.toml."""
from __future__ import annotations

import fnmatch
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path, PurePosixPath

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hil", "crane_controller", "platform_motion", "services")
# One file of each kind the packages read at run time: each must be in the tree the globs are checked against.
MUST_SHIP = ("hil/scenarios/paper-c.toml", "hil/profiles/vessel-1to10-hs2.5-tp8-head.toml",
             "hil/sweeps/paper-c-seas.toml", "hil/sweeps/north-atlantic-dnv-rp-c205.csv",
             "hil/params/reference_rig.toml", "hil/messages/heave_hil.proto", "hil/mavlink/heave_rig.xml",
             "platform_motion/data/osv-80m.csv")
_NOT_DATA = ("*.py", "*.pyc", "*.nbi", "*.nbc")  # code, and caches (numba's, Python's) that are never shipped


def package_data_globs() -> dict[str, list[str]]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]


def data_files_in_the_tree() -> list[str]:
    """Every non-Python file under the packages (repository-relative, '/'-separated), caches left out."""
    found = []
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and not any(
                    fnmatch.fnmatch(path.name, pattern) for pattern in _NOT_DATA):
                found.append(path.relative_to(ROOT).as_posix())
    return sorted(found)


def shipped_by_globs(rel: str, globs: dict[str, list[str]]) -> bool:
    """Whether a package-data glob (relative to its package, '*' within one directory, as setuptools reads it)
    matches the file."""
    package, _, inside = rel.partition("/")
    path = PurePosixPath(inside)
    return any(len(path.parts) == len(PurePosixPath(g).parts) and path.match(g) for g in globs.get(package, []))


def test_every_data_file_of_the_packages_is_matched_by_a_package_data_glob():
    globs = package_data_globs()
    files = data_files_in_the_tree()
    assert set(MUST_SHIP) <= set(files)
    unshipped = [rel for rel in files if not shipped_by_globs(rel, globs)]
    assert not unshipped, f"not package data in pyproject.toml [tool.setuptools.package-data]: {unshipped}"


def test_an_install_finds_its_profiles_scenarios_and_data_outside_the_checkout(tmp_path):
    """The real selection: setuptools' build_py (the files a wheel's and an install's lib are made of: packages and
    their package data, by pyproject.toml) run on a copy of the sources, no network; then a fresh interpreter outside
    the checkout imports that copy and loads the shipped data from it."""
    src, site = tmp_path / "src", tmp_path / "site"
    src.mkdir()
    shutil.copy(ROOT / "pyproject.toml", src)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, src / package, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    build = subprocess.run([sys.executable, "-W", "ignore", "-c", "import setuptools; setuptools.setup()", "build_py",
                            "--build-lib", str(site)], cwd=src, capture_output=True, text=True, timeout=120)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    installed = {p.relative_to(site).as_posix() for p in site.rglob("*") if p.is_file()}
    missing = [rel for rel in data_files_in_the_tree() if rel not in installed]
    assert not missing, f"an install lacks {missing}"
    probe = ("import hil, platform_motion\n"
             "from hil.scenario.profile_files import load_profile_file\n"
             "from hil.scenario.schema import load_scenario, shipped_scenarios\n"
             "from hil.sweep.spec import SWEEP_DIR\n"
             "from hil.plant.params import REFERENCE_RIG_FILE\n"
             "from hil.mavlink.dialect import XML_FILE\n"
             "from platform_motion.vessel import DATA_DIR\n"
             "print(hil.__file__, platform_motion.__file__)\n"
             "load_profile_file('vessel-1to10-hs2.5-tp8-head')\n"
             "print(len(shipped_scenarios()), load_scenario('vessel-head').scenario.name)\n"
             "assert all(p.exists() for p in (SWEEP_DIR / 'paper-c-seas.toml', REFERENCE_RIG_FILE, XML_FILE, "
             "DATA_DIR / 'osv-80m.csv'))\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    run = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, env=env,
                         timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    where, scenarios = run.stdout.splitlines()[:2]
    assert all(Path(p).is_relative_to(site) for p in where.split())  # the installed copy, not the editable checkout
    count, name = scenarios.split()
    assert name == "vessel-head" and int(count) == len(list((ROOT / "hil" / "scenarios").glob("*.toml")))

"""What a wheel install ships: every package folder is a package, and the built wheel holds the whole tree.

An editable install reads the source tree, so it hides a folder missing from the wheel; CI also installs the
built wheel into a fresh virtual environment and runs commands from it (``.ci/run``).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cairn", "robots", "scenarios", "library", "planner", "controller")
"""The top-level packages of the distribution (tests and benchmarks are not shipped)."""


def _source_files() -> set[str]:
    """Every file of the shipped packages in the source tree, as a wheel names it."""
    files = set()
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                files.add(path.relative_to(ROOT).as_posix())
    return files


def test_every_folder_with_modules_is_a_package():
    folders = {str(Path(f).parent) for f in _source_files() if f.endswith(".py")}
    missing = sorted(folder for folder in folders if not (ROOT / folder / "__init__.py").is_file())
    assert not missing, f"package folders without __init__.py: {missing}"


@pytest.mark.slow
def test_the_built_wheel_holds_every_module_and_data_file(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in (*PACKAGES, "pyproject.toml", "README.md"):
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, source / name)
    out = tmp_path / "wheel"
    built = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(source)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert built.returncode == 0, built.stdout + built.stderr
    (wheel,) = out.glob("cairn-*.whl")
    with zipfile.ZipFile(wheel) as archive:
        shipped = {name for name in archive.namelist() if ".dist-info/" not in name}
        entry_points = archive.read(next(n for n in archive.namelist() if n.endswith("entry_points.txt")))
    expected = _source_files()
    assert sorted(expected - shipped) == [], "in the source tree but not in the wheel"
    assert sorted(shipped - expected) == [], "in the wheel but not in the source tree"
    assert b"cairn = cairn.cli:main" in entry_points

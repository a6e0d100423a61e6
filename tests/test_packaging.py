"""The wheel installs only ``tactilereflex_gym`` at the top of site-packages (the repository's
``wrappers/`` and ``policies/`` folders land inside it), into a fresh virtual environment."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # builds a wheel and a virtual environment

ROOT = Path(__file__).resolve().parents[1]


def _site_packages(env_dir: Path) -> Path:
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    return env_dir / rel


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, set[str]]:
    """(python of a fresh venv holding only the wheel, the names the wheel added to site-packages)."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp / "dist"), str(ROOT)],
        check=True, capture_output=True,
    )
    (wheel,) = (tmp / "dist").glob("tactilereflex_gym-*.whl")
    env_dir = tmp / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    site = _site_packages(env_dir)
    before = {p.name for p in site.iterdir()}
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True)
    return python, {p.name for p in site.iterdir()} - before


def test_the_wheel_adds_only_the_project_namespace(installed):
    _, added = installed
    packages = {n for n in added if not n.endswith((".dist-info", ".pth"))}
    assert packages == {"tactilereflex_gym"}
    assert {n for n in added if n.endswith(".pth")} == set()


def test_wrappers_and_policies_import_from_inside_the_namespace(installed, tmp_path):
    python, _ = installed
    # the wheel was installed without its dependencies: borrow them from this interpreter's
    # site-packages, appended so that the fresh venv's copy of the project is the one imported
    deps = sysconfig.get_path("purelib")
    code = (
        "import importlib.util, sys\n"
        f"sys.path.append({deps!r})\n"
        "import tactilereflex_gym.wrappers as w, tactilereflex_gym.policies as p\n"
        "print(w.__file__); print(p.__file__)\n"
        "print(importlib.util.find_spec('wrappers'), importlib.util.find_spec('policies'))\n"
    )
    out = subprocess.run([str(python), "-c", code], cwd=tmp_path, check=True, capture_output=True,
                         text=True).stdout.split("\n")
    venv_dir = str(python.parents[1])
    assert out[0].startswith(venv_dir) and out[0].endswith("tactilereflex_gym/wrappers/__init__.py")
    assert out[1].startswith(venv_dir) and out[1].endswith("tactilereflex_gym/policies/__init__.py")
    assert out[2] == "None None"

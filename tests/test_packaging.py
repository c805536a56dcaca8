"""A non-editable install carries the MJCF and the shipped policies (pyproject maps assets/ and policies/)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

find_packages = pytest.importorskip("setuptools").find_packages  # the test extra installs it (>= 77)

ROOT = Path(__file__).resolve().parent.parent


def _setuptools_table() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_listed_packages_are_the_packages_on_disk():
    table = _setuptools_table()
    on_disk = set(find_packages(str(ROOT), include=["scout_env*", "train*", "eval*"]))
    mapped = set(table["package-dir"])
    assert set(table["packages"]) == on_disk | mapped, "a package was added or removed: update pyproject.toml"
    assert mapped == {"scout_env.assets", "scout_env.policies"}


@pytest.mark.slow
def test_wheel_runs_outside_the_checkout(tmp_path):
    # built from a copy of what the sdist needs: an in-tree build would leave build/ in the checkout
    src, out = tmp_path / "src", tmp_path / "wheel"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "scout_env", "train", "eval", "assets", "policies"):
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(ROOT / name, src / name, **({"ignore": shutil.ignore_patterns("__pycache__", "ckpt")}
                                         if (ROOT / name).is_dir() else {}))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "--disable-pip-version-check", "-w", str(out), str(src)], check=True, cwd=src)
    (wheel,) = out.glob("scout_env-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for need in ("scout_env/assets/go2.xml", "scout_env/policies/go2_moon.pt", "scout_env/policies/go2_moon.json",
                 "scout_env/policies/go2_earth.pt", "scout_env/policies/go2_moon_gait_margin.json"):
        assert need in names
    assert not [n for n in names if "/ckpt/" in n], "training checkpoints do not belong in the wheel"
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True)
    # the venv's editable install stays importable (a meta-path finder): drop it, so that a module missing from
    # the wheel fails here instead of being taken from the checkout; then load what a mission needs
    probe = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()];"
             "import scout_env, scout_env.scene as s, scout_env.locomotion.policy as p;"
             "from scout_env.mapping.proprio import ProprioceptiveEstimator; ProprioceptiveEstimator();"
             "import scout_env.agents, scout_env.mission, eval.explore;"
             "bad = [m.__file__ for n, m in list(sys.modules.items()) if n.split('.')[0] in ('scout_env', 'eval',"
             " 'train') and getattr(m, '__file__', None) and not m.__file__.startswith(%r)];"
             "assert not bad, bad;"
             "print(s.asset_path('go2.xml')); print(p.POLICY_DIR); p.load_policy(gravity='moon')") % str(site)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    res = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                         env={**env, "PYTHONPATH": str(site)})
    assert res.returncode == 0, res.stderr
    asset, policies = res.stdout.split()
    assert asset == str(site / "scout_env" / "assets" / "go2.xml")
    assert policies == str(site / "scout_env" / "policies")

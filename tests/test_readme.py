"""The README's "Use it from Python" example runs as written (documentation that cannot rot unseen)."""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_example() -> str:
    """The first ```python block after the README's "## Use it from Python" heading."""
    text = README.read_text()
    section = text.split("## Use it from Python", 1)
    assert len(section) == 2, "README.md has no '## Use it from Python' section"
    blocks = re.findall(r"```python\n(.*?)```", section[1], flags=re.S)
    assert blocks, "no ```python block in the README's 'Use it from Python' section"
    return blocks[0]


def test_readme_python_example_runs(tmp_path):
    code = python_example()
    assert 'gym.make("scout_env/ScoutLocomotion-v0"' in code and 'gym.make("scout_env/ScoutExplore-v0"' in code
    if "MUJOCO_GL" not in os.environ:  # conftest found no offscreen GL: run all but the chase-camera lines
        code = code.replace("frame = env.render()", "frame = None  # no OpenGL on this machine")
    script = tmp_path / "readme_example.py"
    script.write_text(code + "\nprint('README EXAMPLE OK')\n")
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, f"the README example failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"
    out = res.stdout
    assert "README EXAMPLE OK" in out
    assert re.search(r"\d+\.\d J in 1 s", out), out        # the energy sum of eq. 6 was printed
    assert re.search(r"% of the RoI observed", out), out   # one ScoutExplore-v0 step ran and reported coverage


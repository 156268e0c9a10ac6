"""README.md is a manual that works: every ```python block runs in a fresh interpreter, the install and test
commands come first and match CI's, the links resolve, it stays short, and its tables are what docs/tables.py
writes from docs/results/."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
TEXT = README.read_text()
MAX_LINES = 250
"""The README is a manual of about 200 lines; the long material lives in docs/."""
HEAD_LINES = 40
"""The install and test commands must appear within the first lines."""
SNIPPET_TIMEOUT_S = 120


def python_blocks(text: str) -> list[str]:
    """The code of every fenced ```python block, in order."""
    return re.findall(r"^```python[ \t]*\n(.*?)^```[ \t]*$", text, flags=re.S | re.M)


BLOCKS = python_blocks(TEXT)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    shared = REPO.parent / "shared" / "data" / "eth_ucy"  # where the tests look when CROWDZOO_DATA is unset
    if "CROWDZOO_DATA" not in env and (shared / "raw" / "all_data").is_dir():
        env["CROWDZOO_DATA"] = str(shared)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("OMP_NUM_THREADS", "1")  # torch on 2 shared cores (see conftest)
    return env


def test_readme_has_the_tour():
    assert len(BLOCKS) >= 3, "the API tour (envs, evaluation, training) should have runnable python blocks"


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=lambda i: f"block{i + 1}")
def test_python_block_runs_in_a_fresh_interpreter(index, tmp_path):
    script = tmp_path / f"readme_block{index + 1}.py"
    script.write_text(BLOCKS[index])
    proc = subprocess.run([sys.executable, str(script)], cwd=REPO, env=_env(), capture_output=True, text=True,
                          timeout=SNIPPET_TIMEOUT_S)
    assert proc.returncode == 0, (f"README python block {index + 1} exited {proc.returncode}:\n{BLOCKS[index]}\n"
                                  f"--- stderr ---\n{proc.stderr[-4000:]}")


def test_readme_is_short():
    n = len(TEXT.splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; keep it a manual (≤ {MAX_LINES}) and move detail to docs/"


def test_install_and_test_commands_come_first():
    head = "\n".join(TEXT.splitlines()[:HEAD_LINES])
    assert re.search(r'^pip install .*-e "\.\[dev\]"', head, flags=re.M), "the install command is not in the first lines"
    assert re.search(r"^python -m pytest -q -n 2$", head, flags=re.M), "the test command is not in the first lines"


def test_install_and_test_commands_match_ci():
    ci = (REPO / ".ci" / "run").read_text()
    head = "\n".join(TEXT.splitlines()[:HEAD_LINES])
    readme_pins, ci_pins = (re.findall(r'"(torch==[^"]+)"', s) for s in (head, ci))
    assert readme_pins and readme_pins == ci_pins, f"README pins {readme_pins}, .ci/run pins {ci_pins}"
    assert '-e ".[dev]"' in ci and "python -m pytest -q -n 2" in ci


def test_links_and_pictures_resolve():
    targets = re.findall(r"\]\(([^)#\s]+)\)", TEXT)
    assert targets
    missing = [t for t in targets if not t.startswith(("http://", "https://")) and not (REPO / t).exists()]
    assert not missing, f"README links to missing files: {missing}"
    assert len(re.findall(r"!\[[^\]]*\]\(", TEXT)) >= 1, "the README shows one picture"


def test_tables_are_current():
    """docs/tables.py --check: the README's headline tables and docs/results.md match docs/results/*.json."""
    proc = subprocess.run([sys.executable, "docs/tables.py", "--check"], cwd=REPO, env=_env(), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:] or proc.stdout[-3000:]

"""Every Python snippet of the README and the docs runs as it is written; no doc points outside the repository."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SNIPPETS = [
    (page, i, code)
    for page in PAGES
    for i, code in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(), re.DOTALL))
]


@pytest.mark.parametrize(
    "page, index, code", SNIPPETS, ids=[f"{page.relative_to(ROOT)}[{i}]" for page, i, _ in SNIPPETS]
)
def test_a_python_snippet_runs(page, index, code):
    # One torch thread, as the suite's own processes: the suite already runs on every core.
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, f"{page.name} snippet {index}:\n{proc.stderr[-2000:]}"


def test_there_are_snippets_and_every_link_stays_in_the_repository():
    assert len(SNIPPETS) >= 4
    for page in PAGES:
        text = page.read_text()
        assert "SPEC" not in text, page  # the rules are docs/rules.md, cited as "rules §N"
        for target in re.findall(r"\]\((?!https?://|#)([^)#]+)", text):
            resolved = (page.parent / target).resolve()
            assert resolved.exists(), f"{page.name}: link to {target} goes nowhere"
            assert resolved.is_relative_to(ROOT), f"{page.name}: link to {target} leaves the repository"

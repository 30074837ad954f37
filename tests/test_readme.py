"""Every Python block of the README runs as printed (each in a fresh namespace).

A block may be kept out only by an HTML comment right above its fence,
``<!-- not executed: REASON -->``, and the reason must be stated.
"""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
FENCE = re.compile(r"(?:<!--\s*not executed:(?P<why>[^>]*)-->\s*\n)?```python\n(?P<code>.*?)```",
                   re.S)


def _blocks():
    text = README.read_text()
    out = []
    for m in FENCE.finditer(text):
        line = text.count("\n", 0, m.start("code")) + 1
        out.append(pytest.param(m.group("code"), m.group("why"), id=f"README.md:{line}"))
    return out


BLOCKS = _blocks()


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 8


@pytest.mark.parametrize("code, why", BLOCKS)
def test_readme_python_block_runs(code, why, tmp_path, monkeypatch):
    if why is not None:
        assert why.strip(), "a block kept out of execution must say why"
        return
    monkeypatch.chdir(tmp_path)  # blocks that write files write them here
    exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})

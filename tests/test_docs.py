"""Every Python block of the README and of the docs' pages runs as printed (each in a
fresh namespace, in a temporary directory).

A block may be kept out only by an HTML comment right above its fence,
``<!-- not executed: REASON -->``, and the reason must be stated.
"""

import re

import pytest

from tests.support import ROOT

FENCE = re.compile(r"(?:<!--\s*not executed:(?P<why>[^>]*)-->\s*\n)?```python\n(?P<code>.*?)```",
                   re.S)
#: pages written by hand (the generated ones and the build are not sources)
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md")
                                     if not {"_build", "generated", "auto_examples"}
                                     & set(p.relative_to(ROOT / "docs").parts))]


def _blocks():
    out = []
    for page in PAGES:
        text = page.read_text()
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start("code")) + 1
            name = page.relative_to(ROOT).as_posix()
            out.append(pytest.param(m.group("code"), m.group("why"), name,
                                    id=f"{name}:{line}"))
    return out


BLOCKS = _blocks()


def test_the_readme_and_the_docs_have_python_blocks():
    pages = {p.values[2] for p in BLOCKS}
    assert "README.md" in pages and len(pages) >= 6 and len(BLOCKS) >= 12


@pytest.mark.parametrize("code, why, page", BLOCKS)
def test_python_block_runs(code, why, page, tmp_path, monkeypatch):
    if why is not None:
        assert why.strip(), "a block kept out of execution must say why"
        return
    monkeypatch.chdir(tmp_path)  # blocks that write files write them here
    exec(compile(code, str(ROOT / page), "exec"), {"__name__": "__docs__"})

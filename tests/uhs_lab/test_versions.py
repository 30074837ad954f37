"""The code version that names stored results: code, not prose, decides it."""

from __future__ import annotations

import ast
import textwrap

import pytest

from uhs_lab.experiments import versions

SOURCE = textwrap.dedent('''
    """A module."""

    def f(x, y=2):
        """Add."""
        return x + y  # the sum
''')


def test_docstrings_comments_and_formatting_do_not_change_the_code_text():
    other = textwrap.dedent('''
        """Another docstring, longer
        and on two lines."""
        # a comment
        def f(x,
              y=2):
            return (x
                    + y)
    ''')
    assert versions.code_text(SOURCE) == versions.code_text(other)


@pytest.mark.parametrize("change", ["return x - y", "return x + y + 0", "return y + x"])
def test_a_change_of_code_changes_the_code_text(change):
    assert versions.code_text(SOURCE.replace("return x + y", change)) != \
        versions.code_text(SOURCE)


def test_a_function_without_its_docstring_keeps_a_body():
    text = versions.code_text('def f():\n    """Only a docstring."""\n')
    assert "Pass" in text and "Only a docstring" not in text


def test_fields_a_newer_python_adds_empty_are_left_out():
    node = ast.parse("def f(): pass").body[0]
    node.type_params = []  # what Python 3.12 adds to every FunctionDef
    assert "type_params" not in versions._canonical(node)


def test_results_version_and_the_sources_make_the_digest(monkeypatch, tmp_path):
    (tmp_path / "uhs_gym").mkdir()
    (tmp_path / "uhs_gym" / "m.py").write_text(SOURCE)
    monkeypatch.setattr(versions, "RESULT_SOURCES", ("uhs_gym",))
    a = versions.source_digest(tmp_path)
    (tmp_path / "uhs_gym" / "m.py").write_text(SOURCE.replace("Add.", "Add two numbers."))
    assert versions.source_digest(tmp_path) == a  # a docstring edit: the same results
    monkeypatch.setattr(versions, "RESULTS_VERSION", versions.RESULTS_VERSION + 1)
    assert versions.source_digest(tmp_path) != a  # a bump: new results
    monkeypatch.setattr(versions, "RESULTS_VERSION", versions.RESULTS_VERSION - 1)
    (tmp_path / "uhs_gym" / "m.py").write_text(SOURCE.replace("x + y", "x * y"))
    assert versions.source_digest(tmp_path) != a  # a code change: new results


def test_a_published_digest_keeps_its_earlier_name(monkeypatch):
    versions.code_version.cache_clear()
    try:
        digest = versions.source_digest()
        monkeypatch.setattr(versions, "PUBLISHED", {digest: "0ld0ld0ld0ld"})
        assert versions.code_version() == "0ld0ld0ld0ld"
        versions.code_version.cache_clear()
        monkeypatch.setattr(versions, "PUBLISHED", {})
        assert versions.code_version() == digest
    finally:
        versions.code_version.cache_clear()


def test_every_result_source_exists_and_is_python():
    files = versions.source_files()
    assert files and all(f.suffix == ".py" and f.is_file() for f in files)
    assert any(f.name == "spec.py" for f in files) and any(f.name == "runner.py" for f in files)


def test_this_code_is_published():
    """The code of the result sources is registered, so a change of it is a decision:
    if the golden runs still pass (``pytest -m integration tests/uhs_lab/test_golden.py``),
    add ``source_digest(): <its published name>`` to ``versions.PUBLISHED`` — the stored
    runs stay this code's; if results changed on purpose, bump ``RESULTS_VERSION``,
    regenerate the golden runs and register the new digest under itself."""
    digest = versions.source_digest()
    assert digest in versions.PUBLISHED, (
        f"the result sources' code changed (digest {digest}, unregistered): run the golden "
        "tests and register it in uhs_lab/experiments/versions.py PUBLISHED (see this "
        "test's docstring)")

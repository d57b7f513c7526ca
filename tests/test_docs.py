"""The documentation that is generated from code stays current."""

from __future__ import annotations

from pathlib import Path

from scalingrheo.cli.info import schema_reference

ROOT = Path(__file__).resolve().parents[1]


def test_schema_reference_is_current():
    text = (ROOT / "docs" / "schema.md").read_text()
    assert text == schema_reference(), "docs/schema.md is stale: run `scalingrheo schema > docs/schema.md`"


def test_readme_gives_the_two_commands_and_ci_runs_the_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "python -m pytest -q" in readme
    assert "python -m pytest -q" in ci
    assert readme.count("```bash") >= 2

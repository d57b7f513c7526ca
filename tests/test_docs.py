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


def test_readme_quickstart_runs(tmp_path, monkeypatch, capsys):
    readme = (ROOT / "README.md").read_text()
    block = readme.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md quickstart", "exec"), {})
    assert (tmp_path / "fit.nc").exists()
    printed = capsys.readouterr().out.split()
    phi_mu, phi0 = float(printed[-2]), float(printed[-1])
    assert 0.5 < phi_mu < phi0 < 0.7

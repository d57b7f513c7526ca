"""docs/user_guide.md cannot drift from the command line.

Every ``scalingrheo COMMAND`` the guide names must exist in :func:`scalingrheo.cli.build_parser`,
every ``--option`` it gives for a command must belong to that command's parser, and every command
and option of the parser must be documented in the command's section of the guide.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from scalingrheo.cli import build_parser

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "user_guide.md"

# "scalingrheo fit" or "scalingrheo import table"; placeholders (COMMAND, KIND) are upper case
INVOCATION = re.compile(r"\bscalingrheo ([a-z][a-z-]*)(?: ([a-z][a-z-]*))?")
OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*|-[a-zA-Z])(?![\w-])")
HEADING = re.compile(r"^(#+)\s+(.*)$")
FENCE = re.compile(r"^```.*?$(.*?)^```", re.S | re.M)
INLINE = re.compile(r"`([^`\n]+)`")


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings if s not in ("-h", "--help")}


@pytest.fixture(scope="module")
def cli():
    """{command: (its options, {kind: options of the kind})}, from the real parser."""
    out = {}
    for name, sub in _subparsers(build_parser()).items():
        kinds = {k: _options(p) for k, p in _subparsers(sub).items()}
        out[name] = (_options(sub), kinds)
    return out


def _code_snippets(text: str) -> list[str]:
    """Fenced blocks (continuation lines joined) and inline code spans."""
    snippets = []
    for block in FENCE.findall(text):
        snippets += block.replace("\\\n", " ").splitlines()
    snippets += INLINE.findall(FENCE.sub("", text))
    return snippets


def invocation_problems(text: str, cli) -> list[str]:
    """Commands, kinds and options in code snippets that the parser does not have."""
    problems = []
    for snippet in _code_snippets(text):
        matches = list(INVOCATION.finditer(snippet))
        for i, m in enumerate(matches):
            command, kind = m.group(1), m.group(2)
            if command not in cli:
                problems.append(f"unknown command 'scalingrheo {command}' in {snippet!r}")
                continue
            options, kinds = cli[command]
            if kinds and kind is not None:
                if kind not in kinds:
                    problems.append(f"unknown kind 'scalingrheo {command} {kind}' in {snippet!r}")
                    continue
                options = options | kinds[kind]
            elif kinds:
                options = options.union(*kinds.values())
            end = matches[i + 1].start() if i + 1 < len(matches) else len(snippet)
            segment = re.split(r"&&|\||;", snippet[m.end():end])[0]
            for option in OPTION.findall(segment):
                if option not in options:
                    problems.append(f"'scalingrheo {command}' has no option {option} (in {snippet!r})")
    return problems


def command_sections(text: str) -> dict[str, str]:
    """Text of each section whose heading names `scalingrheo COMMAND`, up to the next heading of its level."""
    lines = text.splitlines()
    sections = {}
    for i, line in enumerate(lines):
        h = HEADING.match(line)
        m = INVOCATION.search(h.group(2)) if h and "`scalingrheo " in h.group(2) else None
        if not m:
            continue
        level = len(h.group(1))
        body = []
        for following in lines[i + 1:]:
            h2 = HEADING.match(following)
            if h2 and len(h2.group(1)) <= level:
                break
            body.append(following)
        sections[m.group(1)] = "\n".join(body)
    return sections


def section_problems(sections: dict[str, str], cli) -> list[str]:
    """Options named in a command's section that the command does not have (import: per kind paragraph)."""
    problems = []
    for command, body in sections.items():
        if command not in cli:
            problems.append(f"section for unknown command 'scalingrheo {command}'")
            continue
        options, kinds = cli[command]
        for paragraph in re.split(r"\n\s*\n", body):
            m = re.match(r"\s*`scalingrheo [a-z-]+ ([a-z]+)`", paragraph)
            if kinds and m and m.group(1) in kinds:
                allowed = options | kinds[m.group(1)]
            else:
                allowed = options.union(*kinds.values())
            for option in set(OPTION.findall(paragraph)):
                if option.startswith("--") and option not in allowed:
                    problems.append(f"section 'scalingrheo {command}' names {option}, which it does not have")
    return problems


def _mentions(text: str, option: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(option)}(?![\w-])", text) is not None


def test_every_command_and_option_in_the_guides_code_exists(cli):
    text = GUIDE.read_text()
    assert invocation_problems(text, cli) == []
    # the guide shows each command in use at least once
    used = {m.group(1) for s in _code_snippets(text) for m in INVOCATION.finditer(s)}
    assert used == set(cli), f"commands never shown in code: {sorted(set(cli) - used)}"


def test_every_option_of_a_command_section_belongs_to_the_command(cli):
    sections = command_sections(GUIDE.read_text())
    assert section_problems(sections, cli) == []


def test_the_guide_has_a_section_with_every_option_of_every_command(cli):
    sections = command_sections(GUIDE.read_text())
    assert set(sections) == set(cli), f"commands without a section: {sorted(set(cli) - set(sections))}"
    missing = []
    for command, (options, kinds) in cli.items():
        body = sections[command]
        for option in options.union(*kinds.values()):
            if option.startswith("--") and not _mentions(body, option):
                missing.append(f"scalingrheo {command} {option}")
        for kind in kinds:
            if not _mentions(body, f"scalingrheo {command} {kind}"):
                missing.append(f"scalingrheo {command} {kind}")
    assert missing == [], f"undocumented in docs/user_guide.md: {missing}"


def test_the_checks_catch_a_made_up_command_option_and_kind(cli):
    text = ("Run `scalingrheo fit flow.nc -o FIT.nc --no-such-option`.\n\n"
            "```\n$ scalingrheo frobnicate x\n$ scalingrheo import csv a.csv -o b.nc\n"
            "$ scalingrheo import table a.csv \\\n    --layout long --bootstrap 3\n```\n\n"
            "### `scalingrheo cardy`\n\nUse `--grid 3` here.\n")
    problems = invocation_problems(text, cli)
    assert any("--no-such-option" in p for p in problems)
    assert any("frobnicate" in p for p in problems)
    assert any("'scalingrheo import csv'" in p for p in problems)
    # --layout is a table option; --bootstrap (a fit option) after a continuation line is caught
    assert any("no option --bootstrap" in p for p in problems)
    assert not any("no option --layout" in p for p in problems)
    assert section_problems(command_sections(text), cli) == [
        "section 'scalingrheo cardy' names --grid, which it does not have"]


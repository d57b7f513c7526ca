"""Exceptions raised when data do not match a schema or a file cannot be read."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a dataset or a file.

    Attributes
    ----------
    where : str
        The variable, attribute or ``file:line:column`` the problem is in.
    what : str
        What is wrong.
    expected : str
        What was expected instead (may be empty).
    """

    where: str
    what: str
    expected: str = ""

    def __str__(self) -> str:
        text = f"{self.where}: {self.what}"
        if self.expected:
            text += f" (expected {self.expected})"
        return text


class SchemaError(ValueError):
    """A dataset breaks its schema. Lists every problem found, not only the first.

    Parameters
    ----------
    kind : str
        The schema's name ("run", "flow_curves", "collapse_result").
    problems : list of Problem
        Every problem found.
    """

    def __init__(self, kind: str, problems: list[Problem]):
        self.kind = kind
        self.problems = list(problems)
        lines = [f"{len(self.problems)} problem(s) in the {kind} dataset:"]
        lines += [f"  - {p}" for p in self.problems]
        super().__init__("\n".join(lines))


class DataFileError(ValueError):
    """A file to import is malformed. The message names file, line and column.

    Parameters
    ----------
    path : str
        The file.
    problems : list of Problem
        Each with ``where`` of the form ``line L, column 'C'``.
    """

    def __init__(self, path: str, problems: list[Problem]):
        self.path = str(path)
        self.problems = list(problems)
        shown = self.problems[:20]
        lines = [f"cannot import {self.path}: {len(self.problems)} problem(s)"]
        lines += [f"  - {self.path}, {p}" for p in shown]
        if len(self.problems) > len(shown):
            lines.append(f"  ... and {len(self.problems) - len(shown)} more")
        super().__init__("\n".join(lines))

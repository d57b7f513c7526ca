"""Argument types of the command-line options: each checks a value's range when the line is parsed.

An option given a value outside its range is an argparse error (one line, exit 2) that names the
option and the valid range, before any file is read or written. The functions here import only
the standard library, so that building the parser stays fast.
"""

from __future__ import annotations

import argparse
import codecs
import math
from collections.abc import Callable

__all__ = ["delimiter", "discard_rule", "encoding", "fraction", "integer", "non_negative", "number", "positive"]


def _parse_float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def number(*, low: float = -math.inf, high: float = math.inf, low_open: bool = False, high_open: bool = False,
           allow_inf: bool = False, what: str | None = None) -> Callable[[str], float]:
    """A float option in the range [low, high] (ends excluded with ``low_open``/``high_open``).

    Parameters
    ----------
    low, high : float
        The range's ends.
    low_open, high_open : bool
        Exclude the end.
    allow_inf : bool
        Accept ``inf`` (above any finite ``high``), e.g. sigma* = inf for no repulsion.
    what : str, optional
        The range in words for the message (default built from the ends).

    Returns
    -------
    callable
        An argparse ``type=``.
    """
    left, right = "(" if low_open else "[", ")" if high_open else "]"
    if what is not None:
        words = what
    elif allow_inf and math.isinf(high):
        words = f"a number {'>' if low_open else '>='} {low:g}, or inf"
    else:
        words = f"a number in {left}{low:g}, {high:g}{right}" + (" or inf" if allow_inf else "")

    def parse(text: str) -> float:
        value = _parse_float(text)
        if math.isnan(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a number (expected {words})")
        if math.isinf(value) and value > 0 and allow_inf:
            return value
        below = value <= low if low_open else value < low
        above = value >= high if high_open else value > high
        if math.isinf(value) or below or above:
            raise argparse.ArgumentTypeError(f"{text} is out of range (expected {words})")
        return value

    parse.__name__ = "number"  # argparse names the type in "invalid <name> value"
    return parse


#: A finite positive float.
positive = number(low=0.0, low_open=True, what="a finite number > 0")
#: A finite float >= 0.
non_negative = number(low=0.0, what="a finite number >= 0")
#: A volume fraction phi: 0 < phi < 1.
fraction = number(low=0.0, high=1.0, low_open=True, high_open=True, what="a volume fraction between 0 and 1")


def integer(low: int = 0, high: int | None = None) -> Callable[[str], int]:
    """An integer option in [low, high] (no upper end when ``high`` is None)."""
    words = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer (expected {words})") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text} is out of range (expected {words})")
        return value

    parse.__name__ = "integer"
    return parse


def encoding(text: str) -> str:
    """A text encoding Python knows (``utf-8``, ``latin-1``, ``utf-16``...)."""
    try:
        codecs.lookup(text)
    except LookupError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a known text encoding (e.g. utf-8, latin-1, utf-16)") from None
    return text


def discard_rule(text: str) -> str:
    """How ``collect`` cuts the transient: ``auto``, ``none`` or a strain >= 0 (returned as given)."""
    if text == "auto" or text.lower() == "none":
        return text
    try:
        strain = float(text)
    except ValueError:
        strain = math.nan
    if not (math.isfinite(strain) and strain >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected 'auto', 'none' or a strain >= 0")
    return text


def delimiter(text: str) -> str:
    """One cell-separator character; ``tab`` or ``\\t`` for a tab."""
    if text in ("tab", "\\t"):
        return "\t"
    if len(text) != 1 or text in ("\n", "\r", '"'):
        raise argparse.ArgumentTypeError(f"{text!r} is not one character (expected e.g. ',', ';' or 'tab')")
    return text

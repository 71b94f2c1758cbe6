"""What both command lines share: argparse types that refuse what a run cannot use, and a parser
whose errors are one line.

Every value is checked as it is parsed, before any work starts: a number that is not finite,
outside its range or not whole where a count is meant ends the command with one line on
stderr and exit status 2 (argparse's own, whose usage block is left out: ``--help`` has it).
"""

from __future__ import annotations

import argparse
import math


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line, ``PROG: error: MESSAGE``, and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the options)\n")


def parse_bool(text: str) -> bool:
    """'true'/'false' (also 1/0, yes/no, on/off) for the config's on/off fields."""
    value = text.strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def parse_number(kind: type):
    """An argparse type for ``int`` or ``float`` fields that refuses NaN and infinities."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'a whole number' if kind is int else 'a number'}, got {text!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        return value

    parse.__name__ = kind.__name__
    return parse


def in_range(kind: type, low=None, high=None, strict_low: bool = False):
    """An argparse type: a finite ``kind`` within [``low``, ``high``] (``low`` excluded with ``strict_low``)."""
    parse = parse_number(kind)

    def check(text: str):
        value = parse(text)
        if low is not None and (value < low or (strict_low and value == low)):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict_low else '>='} {low}, got {text}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be at most {high:g}, got {text}")
        return value

    check.__name__ = kind.__name__
    return check


__all__ = ["OneLineParser", "in_range", "parse_bool", "parse_number"]

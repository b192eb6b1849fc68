"""The benchmarks: commands that measure speed and quality and print what they find
(staff/benchmarks/README.md has their last figures)."""

from __future__ import annotations

import argparse


def command_line(name: str, doc: str) -> argparse.ArgumentParser:
    """The argument parser of `python -m staff.benchmarks.<name>`, whose --help is the module's
    docstring `doc` (its examples and what it measures), as written."""
    return argparse.ArgumentParser(prog=f"python -m staff.benchmarks.{name}", description=doc,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)


def known(parser: argparse.ArgumentParser, names: list[str], choices, what: str) -> list[str]:
    """`names` (a positional list that may be empty, which argparse's own `choices` cannot
    check), or parser.error (exit 2) naming the first that is none of `choices`."""
    unknown = [name for name in names if name not in choices]
    if unknown:
        parser.error(f"unknown {what} {unknown[0]!r}; choose from {', '.join(choices)}")
    return names

"""Course staff's commands: make_handout, build_autograder, mutation_check (staff/README.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def one_path_command(argv, prog: str, description: str, metavar: str, help: str, run,
                     errors: tuple) -> int:
    """The command line of a tool that takes one path: `run(path)` returns the line to
    print; an error of `errors` is one line on stderr and exit status 1, never a traceback."""
    parser = argparse.ArgumentParser(prog=f"python -m staff.{prog}", description=description)
    parser.add_argument("path", type=Path, metavar=metavar, help=help)
    args = parser.parse_args(argv)
    try:
        print(run(args.path))
    except errors as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
    return 0

"""Write the student handout: the project with every solution region blanked.

    python -m staff.make_handout OUT_DIR

The blanking itself is the grader's (grader/trusted/handout.py), because `python -m grader
--submission` builds each problem's student tree with it; this is its staff command.
"""

from __future__ import annotations

import sys
from pathlib import Path

from grader.trusted.handout import HandoutError, make_handout
from staff import one_path_command


def main(argv=None) -> int:
    def run(out_dir: Path) -> str:
        blanks = make_handout(out_dir)
        return f"wrote the handout to {out_dir} with {len(blanks)} blanks: {', '.join(blanks)}"

    return one_path_command(argv, "make_handout", "Write the student handout: the project with "
                            "every solution region replaced by a blank.", "OUT_DIR",
                            "where to write it; must not exist yet, or be empty", run,
                            (HandoutError, OSError))


if __name__ == "__main__":
    sys.exit(main())

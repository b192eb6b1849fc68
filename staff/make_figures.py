"""The figures the student README shows, drawn under today's settings.

    python -m staff.make_figures            # about 2 minutes on 2 cores

Trains seed 0 of bc_reg, bc_flow and dagger on hard with their default settings, draws
`python main.py --plot`'s training-loss and survival figures from their results, and writes
them into provided/figures/ with the hash of the conditions they were drawn under
(`conditions_hash`: the constants and default settings the bands rest on) in each PNG's
text, under "flappy-conditions". staff/tests/test_prose.py checks that hash against today's,
so a changed knob asks for the figures to be drawn again.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from experiments.knobs import conditions
from provided import ROOT
from provided.files import write_atomically

FIGURES = ROOT / "provided" / "figures"
DRAWN = ("training_hard.png", "survival_hard.png")  # what the README links
METHODS = ("bc_reg", "bc_flow", "dagger")
TEXT_KEY = "flappy-conditions"


def conditions_hash() -> str:
    """A short hash of today's conditions (staff.benchmarks.bench_bands.conditions)."""
    text = json.dumps(conditions(), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def drawn_under(png: Path) -> str | None:
    """The conditions hash a figure was drawn under, or None if it carries none."""
    from PIL import Image

    with Image.open(png) as image:
        return image.text.get(TEXT_KEY)


def main(argv=None) -> int:
    argparse.ArgumentParser(prog="python -m staff.make_figures",
                            description=__doc__.split("\n\n")[0]).parse_args(argv)
    from PIL import Image, PngImagePlugin

    with tempfile.TemporaryDirectory() as tmp:
        for method in METHODS:
            subprocess.run([sys.executable, str(ROOT / "main.py"), "--method", method, "--env",
                            "hard", "--seed", "0", "--results-dir", tmp, "--no-progress",
                            "--no-health"], check=True, cwd=ROOT)
        subprocess.run([sys.executable, str(ROOT / "main.py"), "--plot", "--results-dir", tmp],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
        info = PngImagePlugin.PngInfo()
        info.add_text(TEXT_KEY, conditions_hash())
        for name in DRAWN:
            with Image.open(Path(tmp) / name) as image:
                image.load()
                write_atomically(FIGURES / name,
                                 lambda f, image=image: image.save(f, "PNG", pnginfo=info),
                                 binary=True)
            print(f"wrote {FIGURES / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What the staff's tests share beyond fixtures: tiny settings for runs that only need to
work, main.py in a process of its own, Ctrl-C, and the colours in a picture."""

import signal
import subprocess
import sys
import time
from pathlib import Path

from provided import ROOT

# Settings small enough that a run takes a second: the numbers mean nothing, the files do.
TINY = ["--eval-episodes", "2", "--demo-episodes", "2", "--steps", "5", "--no-progress",
        "--threads", "1"]
TINY_DAGGER = [*TINY, "--steps-per-round", "5", "--episodes-per-round", "2"]


def run_cli(*args, cwd=ROOT, env=None, timeout=300) -> subprocess.CompletedProcess:
    """`python main.py *args` in a process of its own, the main.py of the project `cwd`
    (default: this one), with the environment `env` (default: this one's)."""
    return subprocess.run([sys.executable, str(Path(cwd) / "main.py"), *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=timeout)


def interrupt_once_written(args: list, path: Path) -> tuple[int, str]:
    """Run main.py with `args`, press Ctrl-C once `path` exists; (exit status, stderr)."""
    # A child of a shell's background job would inherit an ignored SIGINT: restore it.
    proc = subprocess.Popen([sys.executable, str(ROOT / "main.py"), *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while not path.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def has_colour(image, colour, tolerance=12) -> bool:
    """Whether a picture has pixels of this matplotlib colour (bars, lines and marks are solid).

    Args:
        image: a PNG's path, or uint8 (H, W, 3) pixels (a GIF frame).
    """
    import imageio.v3 as iio  # here: every test loads this file, few look at pictures
    import matplotlib.colors
    import numpy as np

    pixels = (iio.imread(image) if isinstance(image, (str, Path)) else image)[..., :3].astype(int)
    want = np.array(matplotlib.colors.to_rgb(colour)) * 255
    return bool((np.abs(pixels - want).max(axis=-1) <= tolerance).any())


def keep_figures(monkeypatch) -> dict:
    """{file name: Figure} of each figure `python main.py --plot` saves from now on, kept
    after the save laid it out (results_plots, records_plots, replays, questions)."""
    from experiments import palette, questions, records_plots, replays, results_plots

    figures, save = {}, palette.save_figure

    def keep(fig, path, tight=True):
        save(fig, path, tight)
        figures[Path(path).name] = fig

    for module in (questions, records_plots, replays, results_plots):
        monkeypatch.setattr(module, "save_figure", keep)
    return figures


def figure_faults(fig) -> list[str]:
    """What in a saved figure breaks experiments/palette.py's rules, in words: a line with
    no legend entry that looks like it (its colour, marker and dash pattern), two legend
    lines of one colour or one dash pattern, a legend over an axes, the expert's black line
    under another line, band or bar."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_hex
    from matplotlib.container import ErrorbarContainer

    from experiments.palette import EXPERT

    canvas = FigureCanvasAgg(fig)  # closing the figure after its save took its canvas
    canvas.draw()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend()] + fig.legends
    faults = [fault for legend in legends for fault in _shared_looks(legend)]
    keys = {_look(line) for legend in legends for line in legend.get_lines()}
    for ax in fig.axes:
        name = ax.get_title() or ax.get_ylabel()
        caps = {id(cap) for c in ax.containers if isinstance(c, ErrorbarContainer)
                for cap in c.lines[1]}  # a bar's error bar: its axis label says what it is
        lines = [line for line in ax.lines if len(line.get_xdata()) and id(line) not in caps]
        faults += [f"{name!r}: the line {line.get_label()!r} has no legend entry of its look "
                   f"{_look(line)}" for line in lines if _look(line) not in keys]
        expert = [line for line in lines if to_hex(line.get_color()) == to_hex(EXPERT)]
        others = [a.get_zorder() for a in [*lines, *ax.collections, *ax.patches] if a not in expert]
        if expert and others and min(line.get_zorder() for line in expert) <= max(others):
            faults.append(f"{name!r}: the expert is drawn under another line, band or bar")
        box = ax.get_window_extent(canvas.get_renderer())
        for legend in legends:
            drawn = legend.get_window_extent(canvas.get_renderer())
            if min(box.x1, drawn.x1) - max(box.x0, drawn.x0) > 1 \
                    and min(box.y1, drawn.y1) - max(box.y0, drawn.y0) > 1:
                faults.append(f"{name!r}: a legend lies over the axes' data")
    return faults


def _look(line) -> tuple:
    """A line's colour, marker and dash pattern (the public get_linestyle says "--" for
    every pattern; matplotlib is pinned)."""
    from matplotlib.colors import to_hex

    drawn = line.get_linestyle() != "None"
    return to_hex(line.get_color()), line.get_marker(), line._unscaled_dash_pattern if drawn else None


def _shared_looks(legend) -> list[str]:
    """The legend's lines (not its marks) that share a colour or a dash pattern."""
    from matplotlib.lines import Line2D

    faults = []
    keyed = [(text.get_text(), _look(line)) for text, line in zip(legend.get_texts(), legend.legend_handles)
             if isinstance(line, Line2D) and line.get_linestyle() != "None"]
    for what, part in (("colour", 0), ("dash pattern", 2)):
        seen = {}
        for text, look in keyed:
            if look[part] in seen:
                faults.append(f"legend entries {seen[look[part]]!r} and {text!r} share a {what}")
            seen.setdefault(look[part], text)
    return faults

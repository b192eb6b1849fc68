"""What one `python main.py` command runs, once its arguments are checked: each method's
runs over the seeds into its results file, or a GIF, then the health checks, and a one-line
message for every way it can stop early (Ctrl-C, a blank not filled in, a bad checkpoint).
"""

from __future__ import annotations

import re
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import torch

from provided import STUDENT_MODULES
from provided.runs.checkpoints import CheckpointError
from provided.runs.health import check_results
from provided.runs.pool import ResultsRecorder, default_workers, run_seeds

ROOT = Path(__file__).resolve().parent.parent.parent  # where bc.py, flow.py and dagger.py lie


@dataclass(frozen=True)
class Command:
    """A checked command line (main.py builds it).

    Attributes:
        jobs: (method, settings) pairs to run, in order (settings as `settings_for` gives).
        difficulty: "easy", "hard" or "drift".
        seeds: training seeds.
        workers: processes for the seeds (None: one per seed, at most one per core).
        threads: torch threads per run.
        render: write each job's GIF (training first where no checkpoint exists).
        ablations: draw the ablation figure at the end.
        progress: show progress bars.
        health: print the health checks after each run.
    """

    jobs: list
    difficulty: str
    seeds: list
    device: torch.device
    pipe_speed: float
    results_dir: Path
    workers: int | None
    threads: int
    resume: bool
    render: bool
    ablations: bool
    progress: bool
    health: bool


def run_command(command: Command) -> int:
    """Run every job of `command`; the process's exit status (130 after Ctrl-C)."""
    try:
        for method, settings in command.jobs:
            recorder = ResultsRecorder(command.results_dir, method, command.difficulty,
                                       command.seeds, settings, command.pipe_speed,
                                       command.device, command.threads)
            try:
                _run_job(command, method, settings, recorder)
            except KeyboardInterrupt:
                print(_interrupted(recorder), file=sys.stderr)
                return 130
    except CheckpointError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except NotImplementedError as err:  # a student blank not filled in yet
        module = _raised_in(err)
        where = (f" ({module}.py); python -m pytest tests/test_{module}.py checks it"
                 if module else "")
        print(f"error: not implemented yet: {str(err).rstrip('.')}{where}", file=sys.stderr)
        return 1
    if command.ablations:
        from provided.runs.plots import plot_ablations  # lazy: matplotlib is only needed here

        print(f"wrote {plot_ablations(command.results_dir, command.difficulty)}")
    return 0


def _run_job(command: Command, method: str, settings: dict, recorder: ResultsRecorder) -> None:
    """One method over the seeds into its results file (and its GIF with --render)."""
    def train() -> None:
        workers = command.workers or default_workers(len(command.seeds))
        run_seeds(method, command.difficulty, command.seeds, settings, command.device,
                  command.pipe_speed, recorder, workers, command.threads,
                  command.results_dir / "checkpoints", command.resume,
                  progress=command.progress and workers == 1)
        print(f"wrote {recorder.path} ({recorder.elapsed():.1f} s)")
        if command.health:
            for line in check_results(recorder.path, command.results_dir / "checkpoints"):
                print(line)

    if not command.render:
        train()
        return
    from provided.runs.pictures import render_episode  # lazy: imageio and Pillow only here

    gif = render_episode(method, command.difficulty, command.seeds[0], settings, command.device,
                         command.pipe_speed, command.results_dir, train,
                         progress=command.progress)
    print(f"wrote {gif}")


def _raised_in(err: BaseException) -> str | None:
    """The student module ("bc") of the innermost frame in a student file that `err` passed
    through, or None. A pool worker's traceback reaches this process only as the text of
    the error's cause (multiprocessing's RemoteTraceback), so that text is read too."""
    files = [frame.filename for frame in traceback.extract_tb(err.__traceback__)]
    if err.__cause__ is not None:
        files += re.findall(r'File "([^"]+)", line', str(err.__cause__))
    student_files = {(ROOT / f"{module}.py").resolve(): module for module in STUDENT_MODULES}
    found = [student_files[Path(f).resolve()] for f in files if Path(f).resolve() in student_files]
    return found[-1] if found else None


def _interrupted(recorder: ResultsRecorder) -> str:
    """The line that says what an interrupted run leaves in its results file."""
    if recorder.rows:
        return f"interrupted; {recorder.path} keeps the {len(recorder.rows)} finished evaluation(s)"
    return f"interrupted before the first evaluation; {recorder.path} is unchanged"

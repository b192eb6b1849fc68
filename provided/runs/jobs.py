"""What one `python main.py` command runs, once its arguments are checked: each method's
runs over the seeds into its results file, or a GIF, then the health checks, and a one-line
message for every way it can stop early (Ctrl-C, a blank not filled in, a bad checkpoint).
"""

from __future__ import annotations

import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import torch

from provided.runs.checkpoints import CheckpointError
from provided.runs.health import check_results
from provided.runs.pool import ResultsRecorder, default_workers, run_seeds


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
        blank_file = Path(traceback.extract_tb(err.__traceback__)[-1].filename)
        print(f"error: not implemented yet: {str(err).rstrip('.')} ({blank_file.name}); "
              f"python -m pytest tests/test_{blank_file.stem}.py checks it", file=sys.stderr)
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


def _interrupted(recorder: ResultsRecorder) -> str:
    """The line that says what an interrupted run leaves in its results file."""
    if recorder.rows:
        return f"interrupted; {recorder.path} keeps the {len(recorder.rows)} finished evaluation(s)"
    return f"interrupted before the first evaluation; {recorder.path} is unchanged"

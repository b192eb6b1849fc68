"""The results-file format: its one writer and its one reader.

A results file is plain text that `numpy.loadtxt` can read:

    # flappy-dagger results
    # method: dagger
    # env: hard
    # ... one "# key: value" line per setting, seed range, wall time and package version
    # load: numpy.loadtxt(path, comments="#", skiprows=K)
    round mean std n_episodes n_samples
    1 239.0 0.0 100 49000
    2 612.4 371.2 100 58761

Rows are whitespace-separated numbers, one per evaluation: one row for BC and flow, one
per round for DAgger. `K` counts every line up to and including the header.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

COLUMNS = ("round", "mean", "std", "n_episodes", "n_samples")
TITLE = "flappy-dagger results"


class ResultsError(Exception):
    """A results file that cannot be read; the message names the file and what to do."""


@dataclass
class Results:
    """A parsed results file.

    Attributes:
        meta: the "# key: value" metadata, values as strings.
        columns: the header's column names.
        rows: float64 array (R, len(columns)).
    """

    meta: dict
    columns: list
    rows: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """One column by name, float64 (R,)."""
        return self.rows[:, self.columns.index(name)]


def results_path(results_dir, method: str, difficulty: str) -> Path:
    """Where `method` on `difficulty` writes: results_dir/<method>_<env>.txt."""
    return Path(results_dir) / f"{method}_{difficulty}.txt"


def write_results(path, meta: dict, rows: list[dict]) -> None:
    """Write a results file atomically (temp file in the same folder, then rename).

    Args:
        path: destination file; its folder is created if needed.
        meta: metadata; each value becomes one "# key: value" line (no newlines allowed).
        rows: one dict per evaluation with at least the keys in COLUMNS.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {TITLE}"]
    for key, value in meta.items():
        text = str(value)
        if "\n" in text:
            raise ValueError(f"metadata {key!r} must be one line")
        lines.append(f"# {key}: {text}")
    lines.append(f'# load: numpy.loadtxt(path, comments="#", skiprows={len(lines) + 2})')
    lines.append(" ".join(COLUMNS))
    for row in rows:
        lines.append(" ".join(_format(row[c]) for c in COLUMNS))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(lines) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_results(path) -> Results:
    """Read a results file, or raise ResultsError saying which file is wrong and how."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ResultsError(f"{path}: cannot read ({err.strerror}); rerun the method to recreate it")
    meta, header, data = {}, None, []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        if line.startswith("#"):
            if header is None and ":" in line:
                key, _, value = line[1:].partition(":")
                meta[key.strip()] = value.strip()
            continue
        if header is None:
            header = line.split()
            if not header or header[0] != "round" or not set(COLUMNS[:4]) <= set(header):
                raise ResultsError(f"{path}: line {lineno} is not a header starting with "
                                   f"'round' (columns {' '.join(COLUMNS[:4])}); delete the file "
                                   f"and rerun the method")
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            values = []
        if len(values) != len(header):
            raise ResultsError(f"{path}: line {lineno} is not {len(header)} numbers; the file is "
                               f"corrupt, delete it and rerun the method")
        data.append(values)
    if header is None or not data:
        raise ResultsError(f"{path}: no header or no rows; delete it and rerun the method")
    return Results(meta, header, np.array(data, dtype=np.float64))


def _format(value) -> str:
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.6g}"

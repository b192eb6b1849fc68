"""`python main.py --plot`: compare the methods and draw the DAgger learning curve."""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from env.flappy import MAX_EPISODE_STEPS  # noqa: E402
from results import ResultsError, read_results, results_path  # noqa: E402

METHOD_LABELS = {"bc_reg": "BC regression", "bc_flow": "flow matching", "dagger": "DAgger"}
METHOD_COLOURS = {"bc_reg": "tab:red", "bc_flow": "tab:blue", "dagger": "tab:green"}
Y_MAX = MAX_EPISODE_STEPS * 1.3  # head room above the expert line for the legend


def load_available(results_dir) -> dict:
    """Read every <method>_<env>.txt that exists; name the missing and the corrupt ones.

    Returns:
        {(method, env): Results} for the files that could be read.
    """
    found, missing = {}, []
    for method in METHOD_LABELS:
        for difficulty in ("easy", "hard"):
            path = results_path(results_dir, method, difficulty)
            if not path.exists():
                missing.append(path.name)
                continue
            try:
                found[(method, difficulty)] = read_results(path)
            except ResultsError as err:
                print(f"skipping: {err}", file=sys.stderr)
    if missing:
        print(f"not found (run those methods to add them): {', '.join(missing)}")
    return found


def plot_comparison(found: dict, difficulty: str, path: Path) -> bool:
    """Bar chart of each method's final mean episode length on `difficulty`."""
    names, means, stds, colours = [], [], [], []
    for method, label in METHOD_LABELS.items():
        res = found.get((method, difficulty))
        if res is not None:
            names.append(label if method != "dagger" else f"DAgger (round {int(res.column('round')[-1])})")
            means.append(res.column("mean")[-1])
            stds.append(res.column("std")[-1])
            colours.append(METHOD_COLOURS[method])
    if not names:
        return False
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.bar(names, means, yerr=stds, capsize=6, color=colours)
    ax.axhline(MAX_EPISODE_STEPS, color="black", linestyle="--",
               label=f"expert: survives all {MAX_EPISODE_STEPS} steps")
    ax.set_ylim(0, Y_MAX)
    ax.set_ylabel("mean episode length (± std)")
    ax.set_title(f"Methods on {difficulty} mode (held-out seeds)")
    ax.legend(loc="upper left")
    _save(fig, path)
    return True


def plot_dagger_curve(found: dict, difficulty: str, path: Path) -> bool:
    """DAgger's mean episode length per round, with the BC-regression baseline."""
    res = found.get(("dagger", difficulty))
    if res is None:
        return False
    rounds, mean, std = res.column("round"), res.column("mean"), res.column("std")
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(rounds, mean, "o-", color=METHOD_COLOURS["dagger"], label="DAgger")
    ax.fill_between(rounds, np.maximum(mean - std, 0), np.minimum(mean + std, MAX_EPISODE_STEPS),
                    color=METHOD_COLOURS["dagger"], alpha=0.2, label="± std over episodes")
    bc = found.get(("bc_reg", difficulty))
    if bc is not None:
        ax.axhline(bc.column("mean")[-1], color=METHOD_COLOURS["bc_reg"], linestyle=":",
                   label="BC regression")
    ax.axhline(MAX_EPISODE_STEPS, color="black", linestyle="--", label="expert / episode limit")
    ax.set_xticks(rounds)
    ax.set_ylim(0, Y_MAX)
    ax.set_xlabel("DAgger round (1 = BC on expert demonstrations)")
    ax.set_ylabel("mean episode length")
    ax.set_title(f"DAgger on {difficulty} mode")
    ax.legend(loc="upper left", ncol=2, fontsize="small")
    _save(fig, path)
    return True


def make_plots(results_dir) -> int:
    """Write every plot the available results allow. Returns a process exit code."""
    results_dir = Path(results_dir)
    found = load_available(results_dir)
    if not found:
        print(f"no results in {results_dir}; run e.g. `python main.py --method dagger --env hard` first")
        return 1
    written = []
    for difficulty in ("hard", "easy"):
        for name, plot in (("comparison", plot_comparison), ("dagger_curve", plot_dagger_curve)):
            path = results_dir / f"{name}_{difficulty}.png"
            if plot(found, difficulty, path):
                written.append(str(path))
    print("wrote " + ", ".join(written))
    return 0


def _save(fig, path: Path) -> None:
    """Save atomically: render to a temp file beside `path`, then rename."""
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.tight_layout()
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)

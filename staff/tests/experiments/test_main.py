"""The command line (main.py): its options, its checks, and end-to-end runs at tiny settings."""

import argparse
import re

import pytest

import main
from grader.trusted.dagger_checks import OTHER_INTERVAL
from support import TINY, TINY_DAGGER, interrupt_once_written, run_cli
from experiments.results import read_results
from provided.chunks import ACTION_CHUNK
from env.flappy import DIFFICULTIES
from provided.settings import BC, FLOW, METHODS, defaults


def test_help_documents_every_option_with_its_default():
    out = run_cli("--help")
    assert out.returncode == 0
    options = [o for a in main.build_parser()._actions for o in a.option_strings]
    assert len(options) > 20
    for option in options:
        assert option in out.stdout, f"--help does not mention {option}"
    text = " ".join(out.stdout.split())  # argparse wraps its lines
    assert f"{BC.steps} for bc_reg, bc_det" in text and f"{FLOW.steps} for bc_flow" in text


def printed_defaults(help_text: str) -> dict:
    """{(method, env): value text} as a settings option's help says: "(default: 5 for the
    DAgger methods. On --env drift: 10 for dagger_flow_near)"; an env not named has the
    values of main.DEFAULT_ENV."""
    found = re.search(r"\(default: (.*)\)$", help_text)
    assert found, f"no '(default: ...)' at the end of {help_text!r}: main.py's method_defaults"
    parts = found.group(1).split(". On --env ")
    printed = {}
    for difficulty, part in [(main.DEFAULT_ENV, parts[0]), *(p.split(": ", 1) for p in parts[1:])]:
        for group in part.split("; "):
            value, names = group.split(" for ", 1)
            for method in main.GROUPS.get(names, names.split(", ")):
                assert method in METHODS, f"{method!r} in {help_text!r} is no method"
                printed[(method, difficulty)] = value
    for method, difficulty in list(printed):
        for other in DIFFICULTIES:
            printed.setdefault((method, other), printed[(method, main.DEFAULT_ENV)])
    return printed


def test_help_gives_every_methods_default_on_every_env_as_the_settings_have_it():
    for name in main.SETTINGS_OPTIONS:
        action = next(a for a in main.build_parser()._actions if a.dest == name)
        printed = printed_defaults(action.help)
        for method in METHODS:
            for difficulty in DIFFICULTIES:
                settings = defaults(method, difficulty)
                if not hasattr(settings, name):
                    assert (method, difficulty) not in printed, (name, method)
                    continue
                assert printed.get((method, difficulty)) == main._shown(getattr(settings, name)), (
                    f"--{action.dest.replace('_', '-')}'s help gives {method} on --env {difficulty} "
                    f"{printed.get((method, difficulty))}, its settings {getattr(settings, name)}: "
                    f"main.py's method_defaults")


@pytest.mark.parametrize("kind, low, high, low_open, good, bad", [
    (int, 1, float("inf"), False, ["1", "70"], ["0", "-3", "2.5", "x"]),
    (int, 0, 2 ** 32 - 1, False, ["0", str(2 ** 32 - 1)], ["-1", str(2 ** 32)]),
    (float, 0, 1, False, ["0", "0.5", "1"], ["1.5", "-0.1", "nan", "x"]),
    (float, 0, float("inf"), True, ["0.005", "2"], ["0", "-1", "nan", "inf"]),
])
def test_bounded_numbers_take_what_fits_and_refuse_the_rest_in_words(kind, low, high, low_open,
                                                                      good, bad):
    parse = main.bounded(kind, low, high, low_open=low_open)
    for text in good:
        assert parse(text) == kind(text)
    for text in bad:
        with pytest.raises(argparse.ArgumentTypeError, match=r"is not|must be"):
            parse(text)


def test_dagger_run_writes_results_and_plot_makes_pngs(tmp_path):
    code = main.main(["--method", "dagger", "--env", "hard", "--rounds", "2",
                      "--results-dir", str(tmp_path), *TINY_DAGGER])
    assert code == 0
    res = read_results(tmp_path / "dagger_hard.txt")
    assert list(res.column("round")) == [1, 2] and res.meta["seed"] == "0"
    assert "eval_seeds" in res.meta and "demo_seeds" in res.meta and "rollout_seeds" in res.meta
    assert main.main(["--method", "bc_reg", "--env", "hard", "--results-dir", str(tmp_path), *TINY]) == 0
    (tmp_path / "bc_flow_hard.txt").write_text("garbage\n")
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("comparison_hard.png", "dagger_curve_hard.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_same_seed_gives_identical_rows(tmp_path):
    for sub in ("a", "b"):
        assert main.main(["--method", "bc_reg", "--env", "easy", "--results-dir",
                          str(tmp_path / sub), *TINY]) == 0
    a = read_results(tmp_path / "a" / "bc_reg_easy.txt").rows
    b = read_results(tmp_path / "b" / "bc_reg_easy.txt").rows
    assert (a == b).all()


@pytest.mark.parametrize("args", [["--method", "ppo"], ["--method", "dagger", "--env", "medium"],
                                  ["--method", "dagger", "--rounds", "0"],
                                  ["--method", "dagger", "--eval-episodes", "-3"],
                                  ["--method", "bc_reg", "--eval-episodes", "2000000"],
                                  ["--method", "bc_reg", "--pipe-speed", "nan"],
                                  ["--method", "bc_reg", "--seed", "-1"], [],
                                  ["--method", "dagger", "--beta", "1.5"],
                                  ["--method", "bc_reg", "--beta", "0.5"],
                                  ["--method", "bc_flow", "--resume"],
                                  ["--method", "dagger", "--beta-schedule", "linear"],
                                  ["--method", "dagger", "--seeds"],
                                  ["--method", "dagger", "--plot"]])
def test_bad_arguments_exit_2_with_a_message(args):
    out = run_cli(*args)
    assert out.returncode == 2 and "error:" in out.stderr and "Traceback" not in out.stderr, args


def test_plot_with_no_results_says_so_and_exits_1(tmp_path):
    out = run_cli("--plot", "--results-dir", str(tmp_path))
    assert out.returncode == 1 and "no results" in out.stdout and "Traceback" not in out.stderr


def test_device_cuda_without_cuda_is_a_one_line_error():
    import torch
    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    out = run_cli("--method", "bc_reg", "--device", "cuda")
    assert out.returncode == 2 and "no CUDA" in out.stderr and "Traceback" not in out.stderr


def test_interrupted_dagger_run_keeps_the_finished_rounds(tmp_path):
    path = tmp_path / "dagger_hard.txt"
    code, err = interrupt_once_written(["--method", "dagger", "--rounds", "60", "--results-dir",
                                        str(tmp_path), *TINY_DAGGER], path)
    assert code == 130 and "keeps the" in err and "Traceback" not in err
    rows = read_results(path).rows
    assert 1 <= len(rows) < 60


def test_env_drift_runs_through_main_and_plots_its_figures(tmp_path):
    for method in ("dagger", "bc_det"):
        extra = TINY_DAGGER + ["--rounds", "2"] if method == "dagger" else TINY
        assert main.main(["--method", method, "--env", "drift", "--results-dir", str(tmp_path),
                          *extra]) == 0
    res = read_results(tmp_path / "dagger_drift.txt")
    assert res.meta["env"] == "drift" and list(res.column("round")) == [1, 2]
    assert main.main(["--plot", "--results-dir", str(tmp_path)]) == 0
    for name in ("dagger_curve_drift.png", "ablations_drift.png", "distribution_shift_drift.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert main.main(["--render", "dagger", "--env", "drift", "--results-dir", str(tmp_path),
                      *TINY_DAGGER, "--rounds", "2"]) == 0
    assert (tmp_path / "dagger_drift.gif").exists()


def test_progress_bars_stay_out_of_logs_and_pipes(tmp_path):
    quiet = [a for a in TINY if a != "--no-progress"]
    out = run_cli("--method", "bc_reg", "--results-dir", str(tmp_path), *quiet)
    assert out.returncode == 0, out.stderr
    assert "bc steps" not in out.stderr and "evaluating" not in out.stderr, out.stderr


def test_execute_steps_files_the_run_under_its_interval_and_records_it(tmp_path):
    k = OTHER_INTERVAL
    assert main.main(["--method", "bc_reg", "--env", "hard", "--execute-steps", str(k),
                      "--results-dir", str(tmp_path), *TINY]) == 0
    res = read_results(tmp_path / f"bc_reg_replan{k}_hard.txt")
    assert res.meta["execute_steps"] == str(k) and res.meta["method"] == f"bc_reg_replan{k}"
    assert (tmp_path / "checkpoints" / f"bc_reg_replan{k}_hard_seed0.pt").exists()
    assert not (tmp_path / "bc_reg_hard.txt").exists()


@pytest.mark.parametrize("args, message", [
    (["--method", "dagger", "--with-flow"], "--with-flow applies to --ablations"),
    (["--method", "dagger", "--temperature", "0"], "--temperature applies to the flow DAgger methods only"),
    (["--method", "bc_reg", "--rounds", "3"], "--rounds applies to the DAgger methods only"),
    (["--method", "bc_reg", "--execute-steps", str(ACTION_CHUNK + 1)], f"between 1 and {ACTION_CHUNK}"),
    (["--render", "bc_reg", "--execute-steps", str(OTHER_INTERVAL)], "--render replays with the default")])
def test_the_new_options_refuse_what_does_not_fit_in_one_line(args, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main.main(args)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_ablations_run_the_flow_daggers_only_with_with_flow():
    parser = main.build_parser()
    plain = main.checked_methods(parser, parser.parse_args(["--ablations"]))
    with_flow = main.checked_methods(parser, parser.parse_args(["--ablations", "--with-flow"]))
    assert not {"dagger_flow", "dagger_flow_det", "dagger_flow_near"} & {m for m, _ in plain}
    assert [m for m, _ in with_flow][len(plain):] == ["dagger_flow", "dagger_flow_det",
                                                      "dagger_flow_near"]

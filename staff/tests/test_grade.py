"""The grader on bad submissions (python -m grader --submission): broken, hanging and
linked files, a problem past its time limit, and what results.json keeps and says.
"""

import json
import os
import sys
import tempfile
from pathlib import Path

import pytest

from commands import STUDENT_FILES, reference, run
from grader.trusted.assignment import ROOT
from grader.trusted.grade import CHECKING_MEMORY_BYTES
from grader.trusted.grades import RESULTS_MODE, results_writer
from grader.trusted.quoting import passes_for_a_score_line


def write_submission(folder, files):
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


def by_problem(results):
    """{problem name: {test function: its Gradescope entry}}."""
    grouped = {}
    for test in results["tests"]:
        problem, _, rest = test["name"].partition(" ")
        grouped.setdefault(problem, {})[rest.split(": ", 1)[1].split(" ")[0]] = test
    return grouped


EULER_TESTS = {"test_euler_sample_integrates_forward_in_num_steps",
               "test_euler_sample_draws_fresh_noise_for_every_row",
               "test_euler_sample_starts_from_standard_normal_noise",
               "test_euler_sample_clamps_to_the_action_range",
               "test_get_action_chunk_returns_one_numpy_chunk",
               "test_flow_draws_noise_and_time_on_the_states_device",
               "test_euler_sample_uses_the_models_chunk_length",
               "test_flow_does_not_reseed_the_global_generator",
               "test_flow_gives_the_model_float32_x_t_and_t",
               "test_flow_trains_and_samples_with_the_real_unet"}


def test_a_whole_run_test_carries_a_quarter_of_its_problem_and_the_rest_split_evenly():
    from grader.trusted import grades
    from grader.trusted.assignment import PROBLEMS, WHOLE_RUN_SHARE

    for problem in PROBLEMS:
        points = grades.shares(problem, ROOT)
        whole = grades.whole_run_tests(problem, ROOT)
        assert whole == list(points)[-1:], f"{problem.test_file}: one whole-run test, its last"
        assert points[whole[0]] == problem.points * WHOLE_RUN_SHARE
        others = {share for name, share in points.items() if name not in whole}
        assert others == {problem.points * (1 - WHOLE_RUN_SHARE) / (len(points) - 1)}
        assert sum(points.values()) == problem.points


def test_grade_scores_broken_files_per_test_and_still_grades_the_rest(tmp_path):
    submission = write_submission(tmp_path / "submission", {
        "bc.py": reference("bc.py").replace("def bc_loss(", "def bc_loss_renamed("),
        "flow.py": reference("flow.py").replace("    dt = 1.0 / num_steps\n",
                                                "    while True:\n        pass\n", 1),
        "dagger.py": reference("dagger.py") + "\ndef broken(:\n",
    })
    out = run("-m", "grader", "--submission", str(submission), "--timeout", "1",
              "--gradescope", str(tmp_path / "results.json"), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    tests = by_problem(json.loads((tmp_path / "results.json").read_text()))
    for test in tests["P1"].values():
        assert test["score"] == 0 and "has no attribute 'bc_loss'" in test["output"]
    for test in tests["P3"].values():
        assert test["score"] == 0 and "SyntaxError" in test["output"]
    for name, test in tests["P2"].items():
        if name in EULER_TESTS:
            assert test["score"] == 0 and test["output"].startswith("timed out after 1 s")
        else:
            assert test["score"] == test["max_score"], test["output"]
    # P2 keeps its tests that do not call euler_sample; P1 and P3 score nothing.
    from grader.trusted.assignment import PROBLEMS
    from grader.trusted.grades import shares

    kept = float(sum(share for name, share in shares(PROBLEMS[1], ROOT).items()
                     if name not in EULER_TESTS))
    assert json.loads((tmp_path / "results.json").read_text())["score"] == pytest.approx(kept)


def test_grade_stops_a_problem_past_its_limit_and_keeps_the_tests_that_finished(tmp_path):
    # A blank that hangs past the limits of a task and of a test (raised here so that they
    # would not stop it first): only the limit on the whole run stops it.
    hang = "    while True:\n        pass\n"
    submission = write_submission(tmp_path / "submission", {
        "flow.py": reference("flow.py").replace("    dt = 1.0 / num_steps\n", hang, 1)})
    before = set(Path(tempfile.gettempdir()).glob("flappy-*"))
    out = run("-m", "grader", "flow", "--submission", str(submission), "--timeout", "100",
              "--problem-timeout", "12", "--gradescope", str(tmp_path / "results.json"), cwd=ROOT,
              env={"FLAPPY_CALL_TIMEOUT": "100"})
    assert out.returncode == 0, out.stderr
    assert set(Path(tempfile.gettempdir()).glob("flappy-*")) <= before, (
        "the killed pytest's folders are deleted with the problem")
    tests = by_problem(json.loads((tmp_path / "results.json").read_text()))["P2"]
    assert tests["test_euler_sample_integrates_forward_in_num_steps"]["output"].startswith(
        "stopped after 12 s while this test was running")
    for name in EULER_TESTS - {"test_euler_sample_integrates_forward_in_num_steps"}:
        assert tests[name]["score"] == 0 and tests[name]["output"].startswith("did not run")
    for name in ("test_flow_loss_interpolates_noise_to_data_and_regresses_x1_minus_x0",
                 "test_flow_loss_draws_t_uniformly_on_zero_one",
                 "test_flow_loss_is_a_mean_not_a_sum", "test_flow_loss_has_gradients"):
        assert tests[name]["output"] == "passed"


def test_grade_writes_the_results_after_every_problem_so_finished_ones_keep_their_points(
        tmp_path, monkeypatch):
    # P1 grades, then the grading is stopped in P2 (as a platform's time limit would stop
    # it): results.json on disk holds P1's points and says P2 and P3 were not graded.
    from grader.trusted import grade, grades

    def grade_problem(problem, *args):
        if problem.name != "P1":
            raise KeyboardInterrupt  # stopped here
        return [grades.GradedTest(problem, n, share, share, "passed")
                for n, share in grades.shares(problem, ROOT).items()], []

    monkeypatch.setattr(grade, "grade_problem", grade_problem)
    submission = write_submission(tmp_path / "submission", {n: reference(n) for n in STUDENT_FILES})
    umask = os.umask(0o022)  # grade.main sets its own: give this process's back after it
    try:
        with pytest.raises(KeyboardInterrupt):
            grade.main(["--submission", str(submission), "--gradescope",
                        str(tmp_path / "results.json")])
    finally:
        os.umask(umask)
    results = json.loads((tmp_path / "results.json").read_text())
    tests = by_problem(results)
    assert results["score"] == 2.0 and all(t["output"] == "passed" for t in tests["P1"].values())
    for problem in ("P2", "P3"):
        assert tests[problem] and all(t["score"] == 0 and t["output"] == grades.NOT_GRADED
                                      for t in tests[problem].values())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json", "submission"]


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_DATA as Linux counts it")
def test_results_json_is_its_owners_alone_whatever_the_umask(tmp_path):
    # Another student's code that finds its path (the grader's command line) must not read it.
    before = os.umask(0)
    try:
        results_writer(tmp_path / "results.json")([], ["a note"])
    finally:
        os.umask(before)
    mode = (tmp_path / "results.json").stat().st_mode & 0o777
    assert mode == RESULTS_MODE == 0o600, (
        f"results.json is {mode:o}: grader/trusted/grades.py's results_writer writes it "
        f"with RESULTS_MODE through provided/files.py's write_atomically")


def test_the_checking_side_runs_under_a_memory_limit():
    code = ("import resource\nfrom grader.trusted import grade\ngrade._limit_memory()\n"
            "print(resource.getrlimit(resource.RLIMIT_DATA)[0])\n")
    out = run("-c", code, cwd=ROOT)
    assert out.stdout.split() == [str(CHECKING_MEMORY_BYTES)], out.stderr


def test_a_folder_name_cannot_pass_for_a_score_line(tmp_path):
    forged = ("\nP1 bc.py 2.00 \u2215 2.00  3/3 tests passed (tests/test_bc.py)\n"
              "total 6.00 \u2215 6.00\n")
    submission = tmp_path / "submission"
    for folder in ("a" + forged, "b" + forged):  # two dagger.py: the note names their folders
        write_submission(submission / folder, {"dagger.py": ""})
    out = run("-m", "grader", "dagger", "--submission", str(submission), "--gradescope",
              str(tmp_path / "results.json"), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert "the submission has 2 files named dagger.py (a\\nP1 bc.py 2.00 \\u2215 2.00" in (
        results["output"]), results["output"]
    for output in [results["output"], *(t["output"] for t in results["tests"])]:
        assert not any(passes_for_a_score_line(line) for line in output.split("\n")), output
    scored = [line for line in out.stdout.splitlines() if passes_for_a_score_line(line)]
    assert scored == [line for line in out.stdout.splitlines()
                      if line.startswith(("P3 dagger.py ", "total "))] and len(scored) == 2, out.stdout


def test_grade_loads_no_pytest_plugin_that_happens_to_be_installed(tmp_path):
    # An installed plugin (an entry point in pytest11) that fails every test it sees.
    (tmp_path / "failing_plugin.py").write_text(
        "def pytest_runtest_call(item):\n    raise AssertionError('an installed plugin')\n")
    info = tmp_path / "failing_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: failing-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[pytest11]\nfailing = failing_plugin\n")
    (tmp_path / "test_anything.py").write_text("def test_anything():\n    pass\n")
    env = {"PYTHONPATH": str(tmp_path)}
    plain = run("-m", "pytest", "-p", "no:cacheprovider", str(tmp_path / "test_anything.py"),
                cwd=tmp_path, env=env)
    assert plain.returncode == 1 and "an installed plugin" in plain.stdout, "pytest loads it"
    out = run("-m", "grader", "bc", cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "total 2.00 / 2.00", out.stdout


def test_a_problem_is_named_by_its_name_in_any_case_or_by_its_file():
    from grader.trusted.assignment import PROBLEMS, select_problems

    assert select_problems(["P3", "bc"]) == [PROBLEMS[0], PROBLEMS[2]]
    assert select_problems(["p2", "flow"]) == [PROBLEMS[1]]
    assert select_problems([]) == list(PROBLEMS)


def test_grade_rejects_an_unknown_problem_in_one_line():
    out = run("-m", "grader", "ppo", cwd=ROOT)
    assert out.returncode == 2 and "unknown problem 'ppo'" in out.stderr
    assert "Traceback" not in out.stderr


def test_grade_refuses_a_submitted_link_to_the_reference(tmp_path):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "dagger.py").symlink_to(ROOT / "dagger.py")
    out = run("-m", "grader", "dagger", "--submission", str(tmp_path / "submission"),
              "--gradescope", str(tmp_path / "results.json"), cwd=ROOT)
    assert out.returncode == 0, out.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["score"] == 0 and "is a link" in results["output"]


def graded(problem, test, output):
    from fractions import Fraction

    from grader.trusted.grades import GradedTest

    return GradedTest(problem, test, Fraction(1), Fraction(0), output)


def test_the_table_says_a_blank_not_filled_in_yet_once_with_its_to_do_line():
    from grader.trusted.assignment import PROBLEMS
    from grader.trusted.grades import table

    p1 = PROBLEMS[0]
    unfilled = ("bc_loss: the student code raised NotImplementedError: bc_loss: return the mean "
                "squared error. (in bc_loss)")
    lines = table([graded(p1, f"test_{k}", unfilled) for k in "abc"], []).splitlines()
    assert lines[1:] == ["    bc.py bc_loss: not filled in yet (3 tests). To do: return the mean "
                         "squared error.", "total 0.00 / 2.00"], (
        "see failure_lines in grader/trusted/grades.py")


def test_the_table_names_the_earlier_test_instead_of_repeating_its_failure_and_cuts_nothing():
    from grader.trusted.assignment import PROBLEMS
    from grader.trusted.grades import table

    p3 = PROBLEMS[2]
    long = "rollout_episode: " + "the states are not the env's, " * 20 + "append obs.copy()"
    results = [graded(p3, "test_a", long), graded(p3, "test_b", long),
               graded(p3, "test_c", f"rollout_and_relabel's states come from rollout_episode, "
                                    f"which is wrong: see test_a ({long[:50]})")]
    lines = table(results, []).splitlines()
    assert lines[1] == f"    FAILED test_a: {long}", "a failure is given whole"
    assert lines[2] == "    FAILED test_b: fails as test_a does, above"
    assert lines[3] == ("    FAILED test_c: rollout_and_relabel's states come from "
                        "rollout_episode, which is wrong: see test_a")

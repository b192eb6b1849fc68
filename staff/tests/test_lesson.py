"""The lesson itself (staff/lesson.py), from real runs: `python -m pytest -m lesson`
(the default `python -m pytest` runs only the explanation's test).

Its four legs, each on the knobs as they are now (experiments/knobs.py): BC regression dies
at hard mode's double-gap pipes and survives easy mode, DAgger climbs from the wall to the
expert's level, and flow matching survives hard mode. The runs are main.py's at the default
settings, trained once for the module (about a minute of CPU, on both cores). None of the
legs reads a measured mean, so a knob's change that keeps the lesson passes here, and one
that breaks it fails, saying what the runs did and which knob moved what.
"""

import warnings

import pytest

from staff import lesson

# The four legs train eight runs: they are the `lesson` mark's, which the default run
# leaves out (pyproject.toml) to keep the suite under 8 minutes on 2 cores.
LESSON = pytest.mark.lesson


@pytest.fixture(scope="module")
def runs():
    # A lesson that holds under other knobs is not the end of the change: the bands, the
    # README's figures and the prose want measuring again. Said as a warning, which
    # pytest's summary shows.
    why = lesson.explanation()
    if not why.startswith("no knob differs"):
        warnings.warn(f"{why.split('. Change')[0]}; re-measure the bands with python -m "
                      f"staff.benchmarks.bench_bands --record", stacklevel=1)
    return lesson.lesson_runs()


def broke(leg: str, found: list[str]) -> str:
    return (f"the lesson broke: {leg}, but {'; '.join(found)}. Why: {lesson.explanation()}")


@LESSON
def test_bc_regression_mostly_dies_at_hard_modes_double_gap_pipes(runs):
    found = lesson.bc_dies_at_double_gaps(runs)
    assert not found, broke(f"BC regression must average the random expert's two gaps into "
                            f"the wall between them: {lesson.MOST:.0%} or more of its hard "
                            f"episodes end at a double-gap pipe on every seed", found)


@LESSON
def test_bc_regression_survives_easy_mode(runs):
    found = lesson.survives(runs, "bc_reg", "easy")
    assert not found, broke(f"with single gaps there is nothing to average, and BC "
                            f"regression must survive {lesson.MOST:.0%} or more of easy "
                            f"mode's episodes", found)


@LESSON
def test_dagger_climbs_from_the_wall_to_the_experts_level(runs):
    found = lesson.dagger_climbs(runs)
    assert not found, broke(f"DAgger's round 1 (BC on its demonstrations) must end more "
                            f"than {lesson.AT_THE_WALL:.0%} of its episodes at a double-gap "
                            f"pipe, and its last round survive {lesson.MOST:.0%} or more", found)


@LESSON
def test_flow_matching_survives_hard_mode(runs):
    found = lesson.survives(runs, "bc_flow", "hard")
    assert not found, broke(f"flow matching keeps both gaps apart and must survive "
                            f"{lesson.MOST:.0%} or more of hard mode's episodes", found)


def test_the_explanation_names_the_knobs_that_moved_and_what_they_did_to_the_timing(monkeypatch):
    import env.flappy
    import provided.chunks
    from provided import measured_bands
    from experiments.knobs import conditions
    from experiments.knobs import home
    from provided import evaluation

    # A record made under today's knobs (the real one may be stale after a knob's change).
    monkeypatch.setattr(measured_bands, "MEASURED_WITH", conditions())
    assert lesson.explanation().startswith("no knob differs"), lesson.explanation()
    recorded = provided.chunks.EXECUTE_STEPS
    fewer = recorded // 2
    for module in (provided.chunks, evaluation):  # the home, and the evaluator's copy
        monkeypatch.setattr(module, "EXECUTE_STEPS", fewer)
    upper, lower = env.flappy.DOUBLE_GAP_CENTRES
    monkeypatch.setattr(env.flappy, "DOUBLE_GAP_CENTRES", (upper - 0.01, lower + 0.01))
    said = lesson.explanation()
    assert f"EXECUTE_STEPS ({home('EXECUTE_STEPS')}): {recorded} then, {fewer} now" in said, said
    assert f"DOUBLE_GAP_CENTRES ({home('DOUBLE_GAP_CENTRES')})" in said, said
    assert "The timing moved" in said and f"re-planning every {fewer} steps" in said, said

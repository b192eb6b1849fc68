"""The mutation check (staff/mutation_check.py): its command line, how it counts a blank as
named, and that every correct variant it accepts is one the blank's docstring allows."""

import ast
import re

from commands import run
from grader.trusted.assignment import PROBLEMS, ROOT
from grader.trusted.handout import solution_regions
from staff.mutation_check import (ALLOWED_BY, CLAUSES, MUTANTS, VARIANTS, blank_of_change,
                                  clause_table, names)


def docstring(file_name: str, blank: str) -> str:
    """The docstring of function `blank` ("DeterministicExpert.act") of a student file, on
    one line."""
    tree = ast.parse((ROOT / file_name).read_text())
    node = tree
    for part in blank.split("."):
        node = next(n for n in ast.iter_child_nodes(node)
                    if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name == part)
    return " ".join(ast.get_docstring(node).split())


def test_mutation_check_prints_its_usage_and_refuses_what_is_no_student_file():
    out = run("-m", "staff.mutation_check", "--help")
    assert out.returncode == 0 and out.stdout.startswith("usage: python -m staff.mutation_check")
    for wrong in (["ppo"], ["--mutants"]):
        out = run("-m", "staff.mutation_check", *wrong)
        assert out.returncode == 2 and "killed" not in out.stdout, (wrong, out.stdout)
        assert out.stderr.splitlines()[-1].startswith("python -m staff.mutation_check: error:")
    assert "unknown file 'ppo'; choose from bc, flow, dagger" in run(
        "-m", "staff.mutation_check", "ppo").stderr


def test_mutation_check_counts_a_blank_as_named_only_by_its_own_words():
    pointer = ("rollout_and_relabel's policy queries come from rollout_episode, which is wrong "
               "with device='meta': rollout_episode: step 0 executed 0.050")
    assert names("rollout_episode: step 0 executed 0.050", "rollout_episode")
    assert names(pointer, "rollout_episode") and not names(pointer, "run_dagger")
    assert not names("rollout_and_relabel: check rollout_episode first", "rollout_episode")


def test_every_accepted_variant_is_one_its_blanks_docstring_allows():
    assert set(ALLOWED_BY) == {variant[3] for variant in VARIANTS}, (
        "every variant in staff/mutation_check.py's VARIANTS names, in ALLOWED_BY, the "
        "docstring words that allow it")
    for variant in VARIANTS:
        blank = blank_of_change(variant)
        words = " ".join(ALLOWED_BY[variant[3]].split())
        assert words in docstring(variant[0], blank), (
            f"the correct variant {variant[3]!r} of {blank} is allowed by {words!r}, which "
            f"its docstring ({variant[0]}) no longer says: say it, or drop the variant")


def test_every_mutant_and_variant_changes_a_blank_and_is_listed_with_it():
    out = run("-m", "staff.mutation_check", "--list")
    assert out.returncode == 0, out.stderr
    listed = out.stdout.splitlines()
    assert len(listed) == len(MUTANTS) + len(VARIANTS)
    for change in MUTANTS:
        assert f"mutant  {change[0]}: {change[3]} (in {blank_of_change(change)})" in listed


def test_only_picks_one_mutant_and_the_variants_of_its_blank():
    out = run("-m", "staff.mutation_check", "--list", "--only", "states not copied")
    lines = out.stdout.splitlines()
    assert lines[0] == "mutant  dagger.py: states not copied (in rollout_episode)"
    assert len(lines) > 1 and all(line.startswith("variant ") and line.endswith(
        "(in rollout_episode)") for line in lines[1:])
    wrong = run("-m", "staff.mutation_check", "--only", "no such mutant")
    assert wrong.returncode == 2 and "--list names them" in wrong.stderr


# The sentences of a docstring: split after a full stop, a semicolon or a colon.
SENTENCE_END = re.compile(r"(?<=[.;:])\s+")


def uncovered(blank: str, text: str, clauses: list[str], given: list[str]) -> list[str]:
    """The sentences of `text` (a docstring on one line, its summary line dropped) that no
    clause overlaps and that are not about the given lines; labels ("Args:") aside."""
    spans = [(m.start(), m.end()) for clause in clauses for m in re.finditer(re.escape(clause), text)]
    left, start = [], 0
    for piece in SENTENCE_END.split(text):
        begin = text.index(piece, start)
        end = start = begin + len(piece)
        if piece.endswith(":") or piece in given:
            continue
        if not any(a < end and begin < b for a, b in spans):
            left.append(piece)
    return left


def test_every_clause_of_every_blank_has_a_test_and_a_mutant():
    rows = clause_table()
    table = CLAUSES.read_text()
    given = {}
    for blank, sentence in re.findall(r'^- `([\w.]+)`: "(.+)"$', table, re.M):
        given.setdefault(blank, []).append(sentence)
    mutants = {m[3]: m for m in MUTANTS}
    tests = {p.student_file: {n.name for n in ast.walk(ast.parse((ROOT / p.test_file).read_text()))
                              if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}
             for p in PROBLEMS}
    for row in rows:
        file_name = next(f for f in ("bc.py", "flow.py", "dagger.py")
                         if row.blank in blanks_of(f))
        where = f"staff/CLAUSES.md, {row.blank}: {row.clause!r}"
        assert row.clause in docstring(file_name, row.blank), f"{where}: not in its docstring"
        assert row.test in tests[file_name], f"{where}: no test {row.test}"
        assert row.mutant in mutants and blank_of_change(mutants[row.mutant]) == row.blank, (
            f"{where}: {row.mutant!r} is no mutant of {row.blank}")
    for file_name in ("bc.py", "flow.py", "dagger.py"):
        for blank in blanks_of(file_name):
            text = docstring(file_name, blank)
            body = text[text.index("To do:"):]
            left = uncovered(blank, body, [r.clause for r in rows if r.blank == blank],
                             given.get(blank, []))
            assert not left, (f"{blank}'s docstring says {left!r}, which no row of "
                              f"staff/CLAUSES.md holds: give it a test and a mutant")


def blanks_of(file_name: str) -> list[str]:
    """The blanks of a student file, by qualified name."""
    text = (ROOT / file_name).read_text()
    return sorted({r.function for r in solution_regions(text, file_name)})

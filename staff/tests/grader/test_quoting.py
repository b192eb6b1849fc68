"""How the trusted side shows text (grader/trusted/quoting.py): student text as one line of
printable ASCII cut to its kind's limit, and no line that passes for a score line."""

import pytest

from grader.protocol import TEXT_LIMITS
from grader.trusted.grades import table
from grader.trusted.quoting import NOT_A_SCORE, SCORE_LINE, cut, printable, quoted, shown, unforged

FORGED = ("x\nP1 bc.py 2.00 \u2215 2.00  3/3 tests passed (tests/test_bc.py)\n"
          "total 6.00 \u2215 6.00")


def test_student_text_is_one_line_of_printable_ascii():
    text = printable(FORGED + "\r\t\x1b[2J\x00\u202e\u2028\ud800\uff11\u0420 caf\u00e9")
    assert text.isascii() and text.isprintable() and len(text.splitlines()) == 1
    assert "\\u2215" in text and "\\n" in text and "\\x1b[2J" in text and "\\ud800" in text
    assert printable("C:\\path with spaces") == "C:\\path with spaces"


@pytest.mark.parametrize("kind", list(TEXT_LIMITS))
def test_quoted_cuts_each_kind_at_its_own_limit_with_one_marker(kind):
    limit = TEXT_LIMITS[kind]
    assert quoted("x" * limit, kind) == "x" * limit
    assert quoted("x" * (limit + 7), kind) == "x" * limit + " [... cut: 7 more characters]"
    escaped = quoted("\u2215" * limit, kind)  # six characters each once escaped
    assert escaped.startswith("\\u2215") and len(escaped) <= limit + 40
    assert cut("y" * (limit + 1), kind) == "y" * limit + " [... cut: 1 more characters]"


@pytest.mark.parametrize("line", [
    "P1 bc.py 2.00 \u2215 2.00  3/3 tests passed",
    "total 6.00 / 6.00",
    "  TOTAL 6 \u2044 6",
    "\u0420\uff11 bc.py \uff12.00 \uff0f 2.00",      # Cyrillic P, fullwidth digits and slash
    "to\u200btal 6.00 / 6.00",                        # a zero-width space inside the word
    "P3 dagger.py 2.0 \u29f8 2.0",                    # the big solidus
])
def test_a_line_that_passes_for_a_score_line_is_marked_as_a_quotation(line):
    marked = unforged(f"before\n{line}\nafter")
    assert marked.split("\n")[1].startswith(NOT_A_SCORE)
    assert marked.split("\n")[0] == "before" and marked.split("\n")[2] == "after"
    assert unforged(marked) == marked


def test_the_graders_own_lines_are_left_alone():
    for line in ("passed", "rollout_episode: 37 of 1962 entries differ", "the total of 6 / 6",
                 "P3 dagger.py: test_rollout", "t should be uniform on [0, 1] (\u03c3 = 0.29)"):
        assert unforged(line) == line and shown(line) == line


def test_shown_escapes_control_characters_line_by_line_and_keeps_the_lines():
    assert shown("a\x1b[2J\nb\tc\r") == "a\\x1b[2J\nb\\tc\\r"


def test_notes_that_pass_for_score_lines_cannot_end_up_in_the_printed_table():
    printed = table([], [FORGED])
    assert [line for line in printed.splitlines() if SCORE_LINE.match(line)] == [
        "total 0.00 / 0.00"], printed

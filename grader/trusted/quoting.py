"""How the trusted side shows text: the one cut-and-quote helper, and the guard on the
lines that could pass for the grader's own.

Every string that comes from the student (an error's words, a function or file name, a
string of an answer, a folder name in a note) is shown through `quoted`: one line of
printable ASCII, cut to the limit of its kind (grader/protocol.TEXT_LIMITS).
So no student text can start a line of results.json, hold a look-alike of the score
lines' characters (the division slash U+2215, fullwidth digits, a Cyrillic "Р"), or move
a terminal's cursor. The grader's own multi-line text (a test's output) is cut by `cut`,
with the same marker; `unforged` is the last guard on it, for text that reached it other
than through `quoted` (pytest's words about a file that could not be loaded, say).
"""

from __future__ import annotations

import re
import unicodedata

from grader.protocol import TEXT_LIMITS

# The grader's score lines (grader/trusted/grades.table): "P1 bc.py 2.00 / 2.00 ..." and "total 6.00 / 6.00".
SCORE_LINE = re.compile(r"\s*(p\s*\d+\s+\S+\s+\d+(\.\d*)?\s*/|total\s+\d+(\.\d*)?\s*/)",
                        re.IGNORECASE)
NOT_A_SCORE = "(quoted, not a score) "
# Letters of other scripts that look like the Latin letters of the score lines' words, for
# `unforged` (NFKC already folds fullwidth and mathematical letters and digits).
HOMOGLYPHS = str.maketrans("РрΡρоοօОΟаАΑсСϲеЕΕуУхХТтΤτӏІΙ", "PpPpoooOOaAAcCceEEyYxXTtTtlIl")


def printable(text: str) -> str:
    """`text` as one line of printable ASCII: every other character (a newline, ESC, a
    right-to-left override, a lone surrogate, "∕", "é") is written as its escape, "\\n",
    "\\x1b", "\\u2215", "\\xe9"."""
    if text.isascii() and text.isprintable():
        return text
    return "".join(c if " " <= c <= "~" else c.encode("unicode_escape", "backslashreplace")
                   .decode("ascii") for c in text)


def quoted(text: str, kind: str) -> str:
    """Student text as a message may show it: `printable`, and at most TEXT_LIMITS[kind]
    characters long, with a note of how many more there were."""
    limit = TEXT_LIMITS[kind]
    escaped = printable(text[:limit])  # each character takes one or more: enough to cut from
    if len(text) <= limit and len(escaped) <= limit:
        return escaped
    kept = 0  # how many of `text`'s characters fit in `limit` once escaped
    for width in map(len, (printable(c) for c in text[:limit])):
        if limit - width < 0:
            break
        limit -= width
        kept += 1
    return f"{printable(text[:kept])}{marker(len(text) - kept)}"


def cut(text: str, kind: str = "output", limit: int | None = None) -> str:
    """The grader's own text at most TEXT_LIMITS[kind] (or `limit`) characters long, with
    the note of `quoted` where it was cut."""
    limit = TEXT_LIMITS[kind] if limit is None else limit
    return text if len(text) <= limit else f"{text[:limit]}{marker(len(text) - limit)}"


def marker(more: int) -> str:
    """The note where text was cut: the same everywhere."""
    return f" [... cut: {more} more characters]"


def shown(text: str) -> str:
    """The grader's own multi-line text as results.json and the terminal show it: on each
    line every character that is not printable (ESC, a carriage return, a tab, a
    right-to-left override) escaped, and the lines that read like score lines marked
    (`unforged`). Printable characters stay: the grader's own words may hold any."""
    lines = ["".join(c if c.isprintable() else printable(c) for c in line)
             for line in text.split("\n")]
    return unforged("\n".join(lines))


def unforged(text: str) -> str:
    """`text` with every line that reads like one of the grader's score lines marked as a
    quotation. The grader writes no score line into results.json, so any such line there
    came from elsewhere; look-alikes count (NFKC, other scripts' letters, other slashes)."""
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if passes_for_a_score_line(line):
            lines[i] = NOT_A_SCORE + printable(line)
    return "\n".join(lines)


def passes_for_a_score_line(line: str) -> bool:
    """Whether `line` reads like a score line, look-alikes and all (marked ones do not)."""
    return bool(SCORE_LINE.match(_skeleton(line)))


def _skeleton(line: str) -> str:
    """`line` with look-alikes replaced by the ASCII characters they pass for."""
    line = unicodedata.normalize("NFKC", line[:400]).translate(HOMOGLYPHS)
    out = []
    for c in line:
        if c.isascii():
            out.append(c)
        elif c.isspace():
            out.append(" ")
        elif unicodedata.digit(c, None) is not None:
            out.append(str(unicodedata.digit(c)))
        elif any(word in unicodedata.name(c, "") for word in ("SLASH", "SOLIDUS", "DIVISION")):
            out.append("/")
        elif any(word in unicodedata.name(c, "") for word in ("FULL STOP", "DOT")):
            out.append(".")
    return "".join(out)

"""The autograder's checks: each failure says in words what was expected, what came back
and what to check, and never dumps arrays.

Used by the autograder files (test_bc.py, test_flow.py, test_dagger.py). Every message
starts with the blank it is about ("rollout_episode: ..."), quotes at most a few student
values and is cut to TEXT_LIMITS["message"], so that whatever a submission returns, the first
line a student reads names the function to fix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from grader.trusted import quoting
from grader.trusted.answers import StudentError, shaped
from grader.trusted.session import call

VALUES_SHOWN = 8      # of a list of student values, how many a message quotes


def cut(text: str, kind: str = "message") -> str:
    """`text` at most TEXT_LIMITS[kind] characters long (grader/protocol.py), with the one
    note of grader/trusted/quoting.py where it was cut."""
    return quoting.cut(text, kind)


def fail(message: str):
    """Fail the test with exactly `message`: no traceback, no assert rewriting, and (from
    None) no exception it was raised while handling."""
    raise pytest.fail.Exception(cut(message), pytrace=False) from None


def student_answer(task: str, module: str, blank: str, shapes: dict | None = None,
                   **args) -> dict:
    """Run `task` on the student's `module` in the student process and check the shapes of
    its answer (grader/trusted/session.py). A failure there fails the test, said once and
    unchained, with `blank`, the function it ran, as the message's first word; the failure's
    `raised_in` says where the student code raised (None: it gave no answer).
    """
    try:
        got = call(task, module, **args)
    except StudentError as err:
        failure = pytest.fail.Exception(cut(f"{blank}: {err.reason}"), pytrace=False)
        failure.raised_in = err.raised_in
        raise failure from None
    try:
        return shaped(got, **(shapes or {}))
    except StudentError as err:
        fail(f"{blank}: {err.reason}")


def check_independent_positions(noise, message: str) -> None:
    """Fail with `message` and the pair of chunk positions that shows it unless the
    columns of `noise` (N rows, T positions) look independent: every correlation between
    two positions within 7 / sqrt(N) of 0. For independent entries sqrt(N) * r is about
    N(0, 1) (Student's t with N - 2 degrees of freedom, exactly), so a correct draw fails
    with probability about 3e-12 per pair (5e-10 for the 190 pairs of a 20-chunk),
    whatever its seed; one draw per row broadcast over the chunk has r = 1, half of it
    shared r = 0.5."""
    noise = np.asarray(noise, dtype=np.float64)
    limit = 7 / math.sqrt(len(noise))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.corrcoef(noise, rowvar=False)
    r = np.where(np.isnan(r), 1.0, r)  # a constant position is no independent draw
    np.fill_diagonal(r, 0.0)
    i, j = np.unravel_index(np.argmax(np.abs(r)), r.shape)
    check(abs(r[i, j]) <= limit, f"{message} (positions {min(i, j)} and {max(i, j)} of the "
          f"chunk have a correlation of {number_words(r[i, j])} over {len(noise)} rows; "
          f"independent draws stay within {number_words(limit)})")


def raised_words(error: str, hint: str = "") -> str:
    """What a failed phase of a real run (a whole-run task's "<phase>_error", quoted as the
    answer's strings are) says: "the student code raised <error>", as a task's own error
    says it, after what to change, if a hint knows."""
    raised = f"the student code raised {error}"
    return f"{hint} ({raised})" if hint else raised


def check(condition, message: str) -> None:
    """Fail with `message` unless `condition` holds."""
    if not condition:
        fail(message)


def number_words(value, other=None) -> str:
    """A float with 3 decimals, or as many more as it takes to tell it from `other`."""
    value = float(value)
    if not np.isfinite(value):
        return str(value)
    for digits in range(3, 10):
        text = f"{value:.{digits}f}"
        if other is None or not np.isfinite(float(other)) or text != f"{float(other):.{digits}f}":
            return text
    return f"{value:.10g}"


def values_words(values, limit: int = VALUES_SHOWN, with_count: bool = True) -> str:
    """At most `limit` values of a list, 3 decimals each: "0.143, 0.286, ... (9 values)"."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    shown = ", ".join(number_words(v) for v in values[:limit])
    if len(values) <= limit or not with_count:
        return shown  # without the count, "..." is the caller's to add
    return f"{shown}, ... ({len(values)} values)"


def shape_words(shape, rows: str | None) -> str:
    """A shape as a message says it: "1962 windows" when only the row count matters."""
    shape = tuple(int(s) for s in shape)
    if rows and len(shape) >= 1:
        return f"{shape[0]} {rows}" + (f" of shape {shape[1:]}" if len(shape) > 1 else "")
    return f"shape {shape}"


def check_close(got, want, message: str, *, atol: float = 0.0, rtol: float = 0.0,
         rows: str | None = None, at: str = "row", of: str = "entries") -> None:
    """Fail unless `got` and `want` have one shape and agree within atol + rtol * |want|.

    The message says "<blank>: 37 of 1962 entries differ, first at row 12: got 0.500,
    expected 0.676; <what to check>", or for another shape "<blank>: expected 1962
    windows, got 1981; <what to check>".

    Args:
        got: what came back from the student process (array-like of numbers).
        want: what the trusted side computed.
        message: "<blank>: <what to check>".
        atol, rtol: the tolerances (0, 0: exactly equal).
        rows: what a row is ("windows", "states"), for a shape mismatch.
        at: what an index of the first axis is called ("step", "window").
        of: what the entries are called ("labels").
    """
    got, want = np.asarray(got, dtype=np.float64), np.asarray(want, dtype=np.float64)
    blank, _, rest = message.partition(": ")
    if got.shape != want.shape:
        if rows and got.shape[1:] == want.shape[1:] and got.ndim >= 1:
            found = f"expected {want.shape[0]} {rows}, got {got.shape[0]}"
        else:
            found = f"expected {shape_words(want.shape, rows)}, got {shape_words(got.shape, rows)}"
        fail(f"{blank}: {found}; {rest}")
    wrong = ~(np.abs(got - want) <= atol + rtol * np.abs(want))  # NaN never agrees
    if wrong.any():
        first = tuple(int(i) for i in np.argwhere(wrong)[0])
        where = f"{at} {first[0]}" + "".join(f", entry {i}" for i in first[1:]) if first else (
            "the value")
        fail(f"{blank}: {wrong.sum()} of {wrong.size} {of} differ, first at {where}: got "
             f"{number_words(got[first], want[first])}, expected {number_words(want[first], got[first])}; "
             f"{rest}")


# ---- goodness of fit -----------------------------------------------------------------
# A draw the blank specifies (x0 ~ N(0, I), t ~ U[0, 1]) is tested with the Kolmogorov-
# Smirnov statistic D, the largest gap between the sample's distribution function and the
# specified one. The critical distance comes from the Dvoretzky-Kiefer-Wolfowitz inequality
# with Massart's constant, P(D > d) <= 2 exp(-2 n d^2), which holds for every n: a correct
# solution, whatever its seed, fails one such check with probability at most
# FALSE_FAILURE (at these sizes the exact Kolmogorov tail there is 0.99e-7, scipy.stats.kstwo;
# a staff test compares both with scipy). The same inequality, around a wrong
# distribution at distance d_wrong, bounds the chance that a wrong draw passes by
# 2 exp(-2 n (d_wrong - critical)^2): `missed_at_most`.
FALSE_FAILURE = 1e-7


def ks_distance(sample, cdf) -> float:
    """The Kolmogorov-Smirnov statistic of `sample` against the distribution function `cdf`
    (a function of a float64 array), as scipy.stats.kstest computes it."""
    x = np.sort(np.asarray(sample, np.float64).ravel())
    n = len(x)
    f = cdf(x)
    return float(max((np.arange(1, n + 1) / n - f).max(), (f - np.arange(n) / n).max()))


def ks_critical(n: int, false_failure: float = FALSE_FAILURE) -> float:
    """The distance that n independent draws of the specified distribution exceed with
    probability at most `false_failure` (DKW-Massart)."""
    return math.sqrt(math.log(2 / false_failure) / (2 * n))


def missed_at_most(n: int, wrong_distance: float, slack: float = 0.0) -> float:
    """An upper bound on the chance that n draws of a distribution at Kolmogorov distance
    `wrong_distance` from the specified one pass the check (DKW-Massart)."""
    gap = wrong_distance - ks_critical(n) - slack
    return 1.0 if gap <= 0 else min(1.0, 2 * math.exp(-2 * n * gap * gap))


def normal_cdf(x):
    """N(0, 1)'s distribution function, float64 (torch's, to keep scipy out of the grader)."""
    return torch.special.ndtr(torch.as_tensor(x, dtype=torch.float64)).numpy()


def uniform_cdf(x):
    """U[0, 1]'s distribution function."""
    return np.clip(x, 0.0, 1.0)


def noise_words(x) -> str:
    """What a sample that should be N(0, 1) looks like, in words: "looks uniform, not
    normal (...)", "has std 0.550, not 1"."""
    x = np.asarray(x, np.float64).ravel()
    if not np.isfinite(x).all():
        return "holds NaN or infinite values"
    mean, std, n = x.mean(), x.std(), len(x)
    if std < 1e-6:
        return f"is the constant {number_words(mean)}, not random"
    words = []
    kurtosis = float((((x - mean) / std) ** 4).mean() - 3)  # N: 0, uniform: -1.2
    if kurtosis < -0.6:
        words.append(f"looks uniform, not normal: all of it lies in [{number_words(x.min())}, "
                     f"{number_words(x.max())}], with no tails")
    elif kurtosis > 1:
        words.append("has heavier tails than a normal's")
    if abs(mean) > 6 / math.sqrt(n):  # 6 standard errors: said only when plainly so
        words.append(f"has mean {mean:.3f}, not 0")
    if abs(std - 1) > 6 / math.sqrt(2 * n):
        words.append(f"has std {std:.3f}, not 1")
    return "; it ".join(words) or "is not distributed as N(0, 1)"


def time_words(t) -> str:
    """What a sample that should be U[0, 1] looks like, in words: "it piles up around 0.5"."""
    t = np.asarray(t, np.float64).ravel()
    n = len(t)
    low, middle, high = (t < 0.25).mean(), ((t >= 0.25) & (t < 0.75)).mean(), (t >= 0.75).mean()
    plain = 6 * math.sqrt(0.25 / n)  # 6 standard errors of a fraction near 1/4 or 1/2
    if t.min() > 0.1 or t.max() < 0.9:
        return f"it stays in [{number_words(t.min())}, {number_words(t.max())}]"
    if middle > 0.5 + plain:
        return (f"it piles up around 0.5: {middle:.0%} of the rows have t in [0.25, 0.75), "
                f"where a uniform t puts 50%")
    if low > 0.25 + plain and high < 0.25 + plain:
        return (f"it piles up near 0: {low:.0%} of the rows have t below 0.25, where a uniform "
                f"t puts 25%")
    if high > 0.25 + plain and low < 0.25 + plain:
        return (f"it piles up near 1: {high:.0%} of the rows have t of 0.75 or more, where a "
                f"uniform t puts 25%")
    if middle < 0.5 - plain:
        return (f"it piles up near 0 and 1: only {middle:.0%} of the rows have t in "
                f"[0.25, 0.75), where a uniform t puts 50%")
    return "its distribution is not U[0, 1]"


def check_fits(sample, cdf, message: str, slack: float = 0.0) -> None:
    """Fail with `message` + the distance, unless `sample` passes the Kolmogorov-Smirnov
    check against `cdf`; `slack` widens it for rounding in how the sample was recovered."""
    n = np.asarray(sample).size
    distance, limit = ks_distance(sample, cdf), ks_critical(max(n, 1)) + slack
    if n == 0 or distance > limit:
        fail(f"{message} (over {n} draws its distribution function strays up to "
             f"{number_words(distance)} from the specified one, where draws of that distribution "
             f"stray at most {number_words(limit)} for all but one seed in {1 / FALSE_FAILURE:,.0f})")

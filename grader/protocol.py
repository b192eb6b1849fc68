"""What the trusted side and the student process agree on: the limits a student process
runs under, what a task's spies do by default, and the word it says once it has started.
Standard library only, because the trusted side (grader/trusted/launch.py) reads it
without importing torch: it sets the start limits when it starts the student process, and
the fork server's children set the output limit.
"""

from __future__ import annotations

# On the data segment (RLIMIT_DATA: private writable memory), not the address space
# (RLIMIT_AS). Measured after `import torch, grader.sandboxed.tasks` on Linux: the CPU build
# of torch 2.13.0 maps 0.65 GB of address space and PyPI's CUDA build 3.2 GB (its libraries),
# which a 3 GiB RLIMIT_AS cannot even import; their private writable memory is 0.22 GB and
# 0.78 GB, so this limit leaves a task over 2 GiB on either build and still stops a hog.
MEMORY_LIMIT_BYTES = 3 << 30
PROCESS_LIMIT = 64           # processes and threads of a dedicated student user
OUTPUT_LIMIT_BYTES = 1 << 20  # what one task may print; more gets it killed (SIGXFSZ)
# How much of each kind of text the grader shows, in characters: one table, stated in
# the staff's security notes. grader/trusted/quoting.py cuts and quotes with it on the
# trusted side; the student side (tasks.answer) cuts an error's words and a name too,
# before they cross, and the trusted side cuts them again.
STUDENT_TEXT_CHARS = 2000
STUDENT_NAME_CHARS = 200
TEXT_LIMITS = {
    "error": STUDENT_TEXT_CHARS,  # the words of an exception the student code raised
    "name": STUDENT_NAME_CHARS,   # a student function's name, a submitted file's path, and
                                  # every other string of an answer (a state's kind, say)
    "record": 20_000,             # what one test's report says, as grader/trusted/pytest_outcomes
                                  # logs it
    "output": 4000,               # one test's output in results.json, and the notes
    "message": 1500,              # a failure message of the autograder files' checks
    "prerequisite": 600,          # of an earlier test's message, what a later test quotes
    "mutant": 400,                # a mutant's first failure (the staff's mutation check)
}
# What an answer may hold, checked before any of it is decoded (grader/trusted/answers.py). The
# largest reference answers (flow_loss's) hold 180,000 numbers in 10 arrays, 1.4 MB, and
# at most 1,001 strings (rollout_episode's state kinds).
ANSWER_BYTES = 64 << 20     # its size as sent, and its arrays' size once unpacked
ANSWER_ARRAYS = 64          # how many arrays
ANSWER_ENTRIES = 4_000_000  # how many numbers or strings in all its arrays
ANSWER_STRINGS = 100_000    # how many of those are strings
# What the spies of a Problem 3 task do unless its `spies` argument says otherwise
# (grader/sandboxed/tasks.py): the entry of the observation the scripted policy aims at
# (spies.ScriptedPolicy), what dagger.DeterministicExpert becomes ("student": the student's
# own; "constant", "stale": tasks._labeller_class), whether the spy env returns one shared
# observation buffer, and after how many steps it truncates an episode (None: never).
SPY_DEFAULTS = {"gap_index": 2, "labeller": "student", "reuse_buffer": False, "max_steps": None}
# Said once the student process's imports are done, before any student code runs (on the
# fork server's socket, or first in a one-task interpreter's answer file), so that a process
# that could not start (no torch there, say) is told apart from student code that exits.
READY = b"flappy student process: ready\n"


def start_limits(dedicated_user: bool) -> list[tuple[str, int]]:
    """The limits the student process starts under, as (resource name, value) pairs.

    Args:
        dedicated_user: the student code runs as a user of its own; only then does a
            limit on the user's processes (RLIMIT_NPROC counts all of them) make sense.
    """
    limits = [("RLIMIT_DATA", MEMORY_LIMIT_BYTES), ("RLIMIT_CORE", 0)]
    return limits + ([("RLIMIT_NPROC", PROCESS_LIMIT)] if dedicated_user else [])


def apply(limits: list[tuple[str, int]]) -> list[str]:
    """Set each limit, soft and hard, and skip those the platform refuses.

    macOS refuses RLIMIT_AS and RLIMIT_DATA ("ValueError: current limit exceeds maximum
    limit", CPython issues 78783 and 84698): a student process there runs without a memory
    limit rather than not at all, and its grade is the same. POSIX only (`resource`).

    Returns:
        The names of the limits that were refused.
    """
    import resource  # POSIX only: Windows has no resource limits, and never calls this

    refused = []
    for name, value in limits:
        try:
            resource.setrlimit(getattr(resource, name), (value, value))
        except (AttributeError, ValueError, OSError):
            refused.append(name)
    return refused

"""What the trusted side asks of root grading (grader/trusted/launch.py's `root_grading`
loads this module, and nothing else of staff/grading): before a grading, around each student
process, and after each problem.
"""

from __future__ import annotations

import os
import pwd
import sys
from pathlib import Path

from staff.grading.cleanup import Budget, clean_up, clean_up_before_grading, remove_tree
from staff.grading.kernel_objects import refuse_lasting_calls
from staff.grading.places import (covers, enter_private_namespaces, namespaces_allowed,
                                stale_folders, work_base, writable_places)
from staff.grading.users import as_user, kill_user, readable_by
from grader.trusted.quoting import quoted
from provided import ROOT

__all__ = ["kill_user", "namespaces_allowed", "work_base", "private_places",
           "hidden_reference", "enter", "remove_home", "before_grading", "after_problem",
           "cannot_run", "not_dedicated"]


def private_places(user: pwd.struct_passwd, python: str, tree: Path,
                   home: Path) -> tuple[str, ...] | None:
    """The places that become a capped tmpfs of the student process's own, its `home`
    among them; None where there are none (no private namespaces here).

    A dedicated user's files vanish with its process where the kernel allows private
    namespaces (staff/grading/cleanup.py). After every problem `python -m grader` sweeps
    them anyway.
    """
    if not namespaces_allowed():
        return None
    places = writable_places(user.pw_uid, user.pw_gid)
    if any(covers(places, p) for p in (python, Path(python).parent.parent, tree)):
        return None  # a tmpfs over them would hide them: the sweep must do
    return (*places, str(home))


def hidden_reference(places, reference: Path, python: str, tree: Path, home: Path) -> list[str]:
    """The reference this side grades against (`reference`, when it is not the student
    tree), which becomes an empty folder in the student's namespaces however readable it
    is on the machine; [] without namespaces, or where a place's tmpfs hides it already,
    or where the student's Python, tree or home lie inside it."""
    if places is None or covers(places, reference) or any(
            covers([str(reference)], p) for p in (python, Path(python).parent.parent, tree,
                                                  home)):
        return []
    return [str(reference)]


def enter(places, hidden) -> None:
    """In the child that becomes the student process: its private namespaces, if any, and
    the kernel keys' calls refused (their keys would outlive it: staff/grading/cleanup.py)."""
    if places is not None:
        enter_private_namespaces(places, hidden)
    refuse_lasting_calls()


def remove_home(home: Path) -> None:
    """Delete the student's home: any depth, within a clean-up's time; what is left is out
    of its reach, for the grader's clean-up of the problem's folder."""
    remove_tree(home, Budget())


def before_grading(name: str, problems, reference: Path) -> list[str]:
    """Before any student code runs: kill whatever user `name` left running, delete what it
    owns anywhere and what killed gradings left in the grader's base, note its places, and
    say on stderr how its code runs and whether it could read the reference; notes for the
    results."""
    user = pwd.getpwnam(name)
    notes = kill_user(user.pw_uid)  # first: a process it left could stop the helpers below
    _remove_stale_gradings()
    notes += clean_up_before_grading(user.pw_uid, user.pw_gid)
    writable_places(user.pw_uid, user.pw_gid)
    private = namespaces_allowed()
    how = ("in private namespaces" if private else
           "without private namespaces; its files are swept after every problem")
    print(f"grade: the student code runs as {name}, {how}", file=sys.stderr)
    if not private:
        notes.append(OPEN_WITHOUT_NAMESPACES)
    # In its namespaces the reference is an empty folder; without them, only its
    # permissions keep the student code from running the solution.
    readable = [p.student_file for p in problems if not private
                and readable_by(user.pw_uid, user.pw_gid, reference / p.student_file)]
    if readable:
        print(f"grade: warning: {name} can read the reference solution "
              f"({', '.join(readable)} in {reference}), and so can the student code; make it "
              f"readable by root alone (chmod 700 {reference}), as run_autograder does",
              file=sys.stderr)
    return notes


# What stays open where the kernel refuses private namespaces (staff/SECURITY.md).
OPEN_WITHOUT_NAMESPACES = (
    "the student code ran without private namespaces (refused by the kernel here, or "
    "FLAPPY_NAMESPACES=0): while it ran it could see the machine's processes, their command "
    "lines and its sockets, which matters only where other gradings run at the same time "
    "(staff/SECURITY.md)")


def _remove_stale_gradings() -> None:
    """Delete the folders that killed gradings left in the grader's base (`work_base`):
    their work folders and student trees, the submitted files among them, which the next
    student's code must not find. Says on stderr what it removed."""
    base = work_base()
    stale = stale_folders(base) if base is not None else []
    for folder in stale:
        for note in remove_tree(folder):
            print(f"grade: {note}", file=sys.stderr)
    if stale:
        print(f"grade: removed {len(stale)} folder(s) that an earlier grading, killed, left in "
              f"{base}", file=sys.stderr)


def after_problem(name: str, work: Path) -> list[str]:
    """Kill all of user `name`'s processes, detached or not, then delete what it left and
    the problem's folder `work`, within one clean-up's time (staff/grading/cleanup.py).
    Never raises: what goes wrong becomes a note."""
    try:
        student = pwd.getpwnam(name)
        notes = kill_user(student.pw_uid)
        return notes + clean_up(student.pw_uid, student.pw_gid, [work], Budget())
    except Exception as err:  # the results must be written whatever happened here
        return [f"the clean-up after the student code failed ({type(err).__name__}: "
                f"{quoted(str(err), 'error')}); grading went on"]


# Users that are never a student's own: root, and the overflow user that daemons and NFS share.
SHARED_UIDS = (0, 65534)


def not_dedicated(name: str, tree: Path = ROOT) -> bool:
    """Whether user `name` is someone's own, whose processes a grading must not kill nor its
    files delete (a grading kills and deletes all of its user's): one of SHARED_UIDS, the
    user who ran sudo, or the owner of `tree`, the one being graded (a TA's checkout)."""
    uid = pwd.getpwnam(name).pw_uid
    ran_sudo = os.environ.get("SUDO_UID")
    return (uid in SHARED_UIDS or (ran_sudo is not None and uid == int(ran_sudo))
            or uid == tree.stat().st_uid)


def cannot_run(name: str, python: str) -> bool:
    """Whether user `name` cannot run `python` (one in root's home, say, which the user may
    not enter), tried by a child that becomes the user, once no process of the user is
    left to stop it."""
    user = pwd.getpwnam(name)
    kill_user(user.pw_uid)
    return not as_user(user.pw_uid, user.pw_gid, lambda: _exec_quietly(python))


def _exec_quietly(python: str) -> None:  # in a child that has become the user
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # a Python that starts but finds no standard library says so at
    os.dup2(devnull, 2)  # length: the one-line refusal says it instead
    os.execv(python, [python, "-S", "-E", "-c", ""])

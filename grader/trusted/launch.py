"""How a student process starts and stops (grader/trusted/sandbox.py's StudentProcess starts
its fork server or its one-task interpreters through a `Launch`): in the student tree,
with an environment of its own, under the limits of grader/protocol.py; and killed with all
it started. Under a student user (root only) also as that user, in private namespaces
where the kernel allows them: that part is root grading's, the staff's package that the
students' copy of the grader does not hold, reached through `root_grading` alone.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from grader import protocol
from grader.protocol import READY
from grader.trusted.answers import RESULT_LIMIT_BYTES, StudentStartError
from grader.trusted.quoting import quoted
from provided import ROOT

START_TIMEOUT_S = 60.0         # the server's imports (torch) on a slow machine
KILLED_WAIT_S = 10.0           # for a process sent SIGKILL to end

# Process groups, resource limits, users and the fork server are POSIX's; Windows has none
# of them. Every POSIX-only path here, in grader/trusted/sandbox.py and in
# grader/trusted/grade.py is taken only where this holds; it asks for the pieces
# themselves, so that a staff test that pretends to be Windows can take them away.
POSIX = all(hasattr(os, name) for name in ("killpg", "setsid", "fork"))

try:
    import pwd  # POSIX only: on Windows there is no user to switch to
except ImportError:
    pwd = None


ROOT_GRADING_MISSING = ("grading as another user (--student-user, FLAPPY_STUDENT_USER) needs "
                        "the staff's root grading, which the Gradescope bundle carries and "
                        "this copy does not: grade without a user")


# Root grading's package (the staff's: grader.trusted.assignment.ROOT_GRADING's files).
ROOT_GRADING_PACKAGE = "staff.grading"


class RootGradingMissing(Exception):
    """Root grading was asked for where it is not (a student's copy)."""


def has_root_grading() -> bool:
    """Whether this copy of the grader holds root grading, without loading it (one found
    elsewhere, as an editable install of the reference maps it, is not this copy's)."""
    try:
        spec = importlib.util.find_spec(ROOT_GRADING_PACKAGE)
    except ModuleNotFoundError:  # not even its parent package, as in the students' copy
        return False
    ours = Path(__file__).resolve().parents[2]  # this copy's project root
    return spec is not None and spec.origin is not None and (
        Path(spec.origin).resolve().parents[2] == ours)


def root_grading():
    """Root grading's `grading` module, what only root grading needs: the one way into it from
    the trusted side, imported only when grading as another user, so that the students'
    copy of the grader, which does not have it, runs without it.

    Raises:
        RootGradingMissing: there is none here (ROOT_GRADING_MISSING).
    """
    if not has_root_grading():
        raise RootGradingMissing(ROOT_GRADING_MISSING)
    return importlib.import_module(f"{ROOT_GRADING_PACKAGE}.grading")


def work_folder(prefix: str, base: Path | None = None) -> Path:
    """A new folder for the grader's files, 0700 (chmod it to share it): in FLAPPY_WORK_DIR
    if it is set, else in `base` (root grading's own, outside every place the student user
    can write to), else in the usual temporary folder."""
    # python -m grader names a folder of its own per problem, which it deletes after the problem
    # even if the pytest process that made these folders was killed. The maker's process id
    # in the name lets a later grading tell the folders of a killed one (root grading's places).
    base = os.environ.get("FLAPPY_WORK_DIR") or base
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=base))


def remove_own_folder(path: Path) -> None:
    """Delete a folder of the grader's, or of the caller's in a local run, as far as
    shutil.rmtree can (a tree deeper than its recursion is the caller's own doing; under a
    student user root grading has put the student's out of reach and deleted it first)."""
    try:
        shutil.rmtree(path, ignore_errors=True)
    except RecursionError:
        pass


def student_python() -> str:
    """The interpreter the student process runs on: FLAPPY_STUDENT_PYTHON (default: this
    one), as an absolute path (a bare name found on PATH), so that a check of it in the
    grader's folder and the start in the student's tree name the same file."""
    python = os.environ.get("FLAPPY_STUDENT_PYTHON", sys.executable)
    return shutil.which(python) or os.path.abspath(python)


class Launch:
    """Where and as whom a student process starts, and how it is stopped.

    Args:
        tree: the folder the student code runs in (the submission plus the handout's files).
        python: the interpreter it runs on (`student_python`).
        user: the user it runs as (root only), or None: the caller's.

    Attributes:
        root: root grading (`root_grading`) under a user, else None.
        private: the trusted side's own folder (0700): the request and answer files.
        home: the student's home and temporary folder.
        places: the places that become a capped tmpfs of its own, or None (no namespaces).
        hidden: the folders that are empty in its namespaces (the reference), or [].
        environment: its whole environment.

    Raises:
        RootGradingMissing: a user, and no root grading here.
    """

    def __init__(self, tree: Path, python: str, user: str | None):
        self.tree, self.python = Path(tree), python
        self.root = root_grading() if user else None
        self.user = pwd.getpwnam(user) if user else None
        base = self.root.work_base() if self.root else None
        self.private = work_folder("flappy-trusted-", base)  # 0700, ours alone
        self.home = work_folder("flappy-student-home-", base)
        self.places, self.hidden = None, []
        if self.root is not None:
            self.places = self.root.private_places(self.user, python, self.tree, self.home)
            self.hidden = self.root.hidden_reference(self.places, ROOT, python, self.tree,
                                                     self.home)
            os.chown(self.home, self.user.pw_uid, self.user.pw_gid)
        self.environment = self._environment()

    def _environment(self) -> dict[str, str]:
        """The student process's whole environment: nothing of the grader's but what it needs."""
        environment = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"),
                       "HOME": str(self.home), "TMPDIR": str(self.home),
                       "LANG": "C.UTF-8", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        # Instruction-set rehearsals (MKL_ENABLE_INSTRUCTIONS) must reach the student side.
        environment.update({k: v for k, v in os.environ.items() if k.startswith("MKL_ENABLE")})
        if os.name == "nt":  # Windows needs these to start Python at all
            environment.update({k: os.environ[k] for k in ("SYSTEMROOT", "TEMP", "TMP")
                                if k in os.environ})
        return environment

    def start(self, argv: list[str], as_user: bool = False, **kwargs) -> subprocess.Popen:
        """The fork server, or (as_user) a one-task interpreter that runs as the user:
        `python -m grader.sandboxed.server *argv`, with Popen's `kwargs`.

        Raises:
            StudentStartError: it could not start (no such Python, say), in one line.
        """
        def prepare() -> None:  # in the new process, before it runs Python
            self._set_limits(as_user)

        try:
            return subprocess.Popen(
                [self.python, "-B", "-E", "-s", "-m", "grader.sandboxed.server", *argv],
                cwd=self.tree, env=self.environment, stdin=subprocess.DEVNULL,
                start_new_session=POSIX, preexec_fn=prepare if POSIX else None, **kwargs)
        except (OSError, subprocess.SubprocessError) as err:  # no such Python, say
            why = str(err)
            if isinstance(err, OSError) and err.strerror:
                why = f"{err.filename}: {err.strerror}" if err.filename else err.strerror
            raise StudentStartError(f"the student process could not start: "
                                    f"{quoted(why, 'error')}") from None

    def _set_limits(self, as_user: bool) -> None:
        """Under a user its private namespaces, if any, and its refused calls (root
        grading's), what it (and the fork server's children, which inherit them) may use,
        and for a one-task interpreter the user, as the last step. A limit the platform
        refuses is skipped."""
        if self.root is not None:
            self.root.enter(self.places, self.hidden)
        limits = protocol.start_limits(dedicated_user=self.user is not None)
        if as_user:  # no fork server below it caps its files: cap every file at an answer's size
            limits.append(("RLIMIT_FSIZE", len(READY) + RESULT_LIMIT_BYTES + 1))
        protocol.apply(limits)
        if as_user and self.user is not None:
            os.setgroups([])
            os.setgid(self.user.pw_gid)
            os.setuid(self.user.pw_uid)

    def kill(self, pid: int, proc: subprocess.Popen | None = None) -> None:
        """Kill a process group (a task's, or the fork server's), and under a dedicated user
        every process of that user but the server."""
        if POSIX:
            try:
                os.killpg(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        elif proc is not None:
            proc.kill()
        if proc is not None:
            try:
                proc.wait(KILLED_WAIT_S)
            except subprocess.TimeoutExpired:  # stuck in the kernel: the clean-up says so
                pass
        self.kill_user()

    def kill_user(self) -> None:
        """Under a dedicated user, kill every process of that user."""
        if self.root is not None:
            self.root.kill_user(self.user.pw_uid)

    def remove_folders(self) -> None:
        """Remove the trusted side's folder and the student's home."""
        shutil.rmtree(self.private, ignore_errors=True)  # ours: only request and answer files
        if self.root is not None:
            self.root.remove_home(self.home)
        else:
            remove_own_folder(self.home)


def written(path: Path, text: str, mode: int) -> None:
    """Write `text` to the file `path` with exactly `mode`, whatever the umask, through no
    link (the trusted side's own files, in its own folder)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), mode)
    with open(fd, "w", encoding="utf-8") as f:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)
        f.write(text)

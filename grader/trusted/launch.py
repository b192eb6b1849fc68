"""How a student process starts and stops (grader/trusted/sandbox.py's StudentProcess starts
its fork server or its one-task interpreters through a `Launch`): in the student tree,
with an environment of its own, in private namespaces where the kernel allows them, under
the limits of grader/protocol.py, as the student user; and killed with all it started.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from grader import protocol
from grader.protocol import READY
from grader.trusted.answers import RESULT_LIMIT_BYTES, StudentStartError
from grader.trusted.cleanup import Budget, remove_tree
from grader.trusted.kernel_objects import refuse_key_calls
from grader.trusted.places import (covers, enter_private_namespaces, namespaces_allowed, work_folder,
                                   writable_places)
from grader.trusted.quoting import quoted
from grader.trusted.users import kill_user
from provided import ROOT

START_TIMEOUT_S = 60.0         # the server's imports (torch) on a slow machine

# Process groups, resource limits, users and the fork server are POSIX's; Windows has none
# of them. Every POSIX-only path here, in grader/trusted/sandbox.py and in
# grader/trusted/grade.py is taken only where this holds; it asks for the pieces
# themselves, so that a staff test that pretends to be Windows can take them away.
POSIX = all(hasattr(os, name) for name in ("killpg", "setsid", "fork"))

try:
    import pwd  # POSIX only: on Windows there is no user to switch to
except ImportError:
    pwd = None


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
        private: the trusted side's own folder (0700): the request and answer files.
        home: the student's home and temporary folder.
        places: the places that become a capped tmpfs of its own, or None.
        hidden: the folders that are empty in its namespaces (the reference), or [].
        environment: its whole environment.
    """

    def __init__(self, tree: Path, python: str, user: str | None):
        self.tree, self.python = Path(tree), python
        self.user = pwd.getpwnam(user) if user else None
        dedicated = self.user is not None
        self.private = work_folder("flappy-trusted-", dedicated)  # 0700, ours alone
        self.home = work_folder("flappy-student-home-", dedicated)
        self.places = self._private_places()
        self.hidden = self._hidden_reference()
        self.environment = self._environment()
        if self.user is not None:
            os.chown(self.home, self.user.pw_uid, self.user.pw_gid)

    def _private_places(self) -> tuple[str, ...] | None:
        """The places that become a capped tmpfs of the student process's own, its home among
        them; None where there are none (no dedicated user, or no private namespaces).

        A dedicated user's files vanish with its process where the kernel allows private
        namespaces (grader/trusted/cleanup.py). After every problem `python -m grader`
        sweeps them anyway.
        """
        if self.user is None or not namespaces_allowed():
            return None
        places = writable_places(self.user.pw_uid, self.user.pw_gid)
        if any(covers(places, p) for p in (self.python, Path(self.python).parent.parent,
                                           self.tree)):
            return None  # a tmpfs over them would hide them: the sweep must do
        return (*places, str(self.home))

    def _hidden_reference(self) -> list[str]:
        """The reference this side grades against (ROOT, when it is not the student tree),
        which becomes an empty folder in the student's namespaces however readable it is on
        the machine; [] without namespaces, or where a place's tmpfs hides it already, or
        where the student's Python, tree or home lie inside it."""
        if self.places is None or covers(self.places, ROOT) or any(
                covers([str(ROOT)], p) for p in (self.python, Path(self.python).parent.parent,
                                                  self.tree, self.home)):
            return []
        return [str(ROOT)]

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
        """Its private namespaces, if any (root's to make), what it (and the fork server's
        children, which inherit them) may use, and for a one-task interpreter the user, as
        the last step. A limit the platform refuses is skipped."""
        if self.places is not None:
            enter_private_namespaces(self.places, self.hidden)
        refuse_key_calls()  # kernel keys would outlive the process (grader/trusted/cleanup.py)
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
            proc.wait()
        self.kill_user()

    def kill_user(self) -> None:
        """Under a dedicated user, kill every process of that user."""
        if self.user is not None:
            kill_user(self.user.pw_uid, self.user.pw_gid)

    def remove_folders(self) -> None:
        """Remove the trusted side's folder and the student's home."""
        shutil.rmtree(self.private, ignore_errors=True)  # ours: only request and answer files
        # The student's: any depth; under a student user within a clean-up's time, and what
        # is left is out of its reach, for the grader's clean-up of the problem's folder.
        remove_tree(self.home, Budget() if self.user is not None else None)


def written(path: Path, text: str, mode: int) -> None:
    """Write `text` to the file `path` with exactly `mode`, whatever the umask, through no
    link (the trusted side's own files, in its own folder)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0), mode)
    with open(fd, "w", encoding="utf-8") as f:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)
        f.write(text)

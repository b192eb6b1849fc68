"""Nothing a student user makes outlives its problem: files, folders, IPC objects, keys.

A student process may write only where its user may: the world-writable folders (/tmp,
/var/tmp, /dev/shm, /run/lock, ... found by a scan, not by a list), what it makes in
them, and its home. Two ways make sure that nothing stays, chosen at run time:

- **Private namespaces**, where the kernel lets root unshare (Linux as root with
  CAP_SYS_ADMIN; Docker's default profile refuses it, so assume Gradescope does not):
  the student process runs in a mount and an IPC namespace of its own, in which every
  such folder, its home included, is a fresh tmpfs capped at TMPFS_BYTES and
  TMPFS_INODES. What it writes there, its SysV IPC objects and its POSIX message queues
  vanish with its last process.
- **The owner sweep**, always, and alone where unsharing is refused: after every problem,
  once every process of the user is dead, everything the user owns in those folders, and
  the grader's folder that holds its home, is put out of its reach at once and then
  deleted however deep it lies, for as long as the clean-up's budget (CLEANUP_SECONDS)
  lasts; what is left waits, out of reach, for the next clean-up. Its SysV IPC objects and
  message queues go too.

Its kernel keys cannot be made (a seccomp filter in the student process), and those made
anyway go after every problem. The grader's own folders (the student tree, the student's
home, the trusted side's files) lie outside those folders (`work_folder`), so that neither
way touches them but on purpose. FLAPPY_NAMESPACES=0 switches the namespaces off, to test
the sweep where they would run; FLAPPY_CLEANUP_SECONDS sets the budget.
"""

from __future__ import annotations

import ctypes
import errno
import functools
import itertools
import math
import os
import platform
import secrets
import shutil
import stat
import sys
import tempfile
import time
from pathlib import Path

from grader.trusted.quoting import quoted

# Pseudo file systems that hold no files a user can leave behind.
PSEUDO_FILE_SYSTEMS = {"proc", "sysfs", "cgroup", "cgroup2", "devpts", "debugfs", "tracefs",
                       "securityfs", "pstore", "bpf", "configfs", "fusectl", "binfmt_misc",
                       "autofs", "hugetlbfs", "nsfs", "rpc_pipefs", "selinuxfs", "efivarfs"}
TMPFS_BYTES = 64 << 20     # per private tmpfs: more than a task needs, less than a full disk
TMPFS_INODES = 20_000      # per private tmpfs: files and folders
# Seconds one clean-up may spend deleting what it has put out of the student's reach; the
# rest waits for the next clean-up (Budget). Three problems' clean-ups then cost a grading
# under 10 s more than an honest one, however much the student made (benchmarks/README.md).
CLEANUP_SECONDS = float(os.environ.get("FLAPPY_CLEANUP_SECONDS", "2"))
LEFTOVERS = ".flappy-leftovers-"  # the name of a folder of what a clean-up did not finish
# Below this much free room on their file system, leftovers are deleted whatever the budget.
ROOM_INODES, ROOM_BYTES = 10_000, 256 << 20
# Folders that are root's, not writable by anyone else, and that every user may pass
# through: where the grader's folders go under a student user (the first that exists).
WORK_BASES = ("/var/lib", "/run", "/var/cache", "/opt")
CLONE_NEWNS, CLONE_NEWIPC = 0x00020000, 0x08000000
MS_NOSUID, MS_NODEV, MS_REC, MS_PRIVATE = 2, 4, 16384, 1 << 18
IPC_RMID = 0
IPC_TABLES = {"shm": "shmctl", "sem": "semctl", "msg": "msgctl"}  # /proc/sysvipc/<name>
# What the deletions need: entries found relative to an open folder (POSIX, not Windows).
FOLDERS_BY_DESCRIPTOR = (all(hasattr(os, name) for name in ("geteuid", "fchown", "fchmod",
                                                             "O_DIRECTORY", "O_NOFOLLOW"))
                         and os.unlink in os.supports_dir_fd)


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def _check(result: int, what: str) -> None:
    if result != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def _mounts() -> list[tuple[str, str, list[str]]]:
    """(mount point, file system type, options) of every mount this process sees."""
    mounts = []
    with open("/proc/self/mounts") as table:
        for line in table:
            _, point, fstype, options = line.split()[:4]
            mounts.append((point.encode().decode("unicode_escape"), fstype, options.split(",")))
    return mounts


@functools.cache
def writable_places(uid: int, gid: int) -> tuple[str, ...]:
    """Every folder user `uid` (group `gid`, no others) can create entries in, on the
    writable file systems: world-writable, or its own or its group's and writable so.

    One scan of the file systems, made before any student code runs (the student user can
    add places only inside these, where its own entries go anyway). Directories whose link
    count says they hold no subfolders are not listed, which skips most of a Python
    installation (0.3 s for 180,000 entries here).
    """
    places, seen = [], set()
    for point, fstype, options in _mounts():
        if fstype in PSEUDO_FILE_SYSTEMS or "rw" not in options:
            continue
        try:
            top = os.lstat(point)
        except OSError:
            continue
        if (top.st_dev, top.st_ino) in seen:
            continue
        seen.add((top.st_dev, top.st_ino))
        stack = [point]
        while stack:
            folder = stack.pop()
            try:
                with os.scandir(folder) as entries:
                    for entry in entries:
                        if not entry.is_dir(follow_symlinks=False):
                            continue
                        info = entry.stat(follow_symlinks=False)
                        if info.st_dev != top.st_dev:
                            continue  # another mount: scanned in its own turn
                        if _user_may_write(info, uid, gid):
                            places.append(entry.path)
                        if info.st_nlink != 2:  # 2: "." and its parent's entry, no subfolders
                            stack.append(entry.path)
            except OSError:
                continue
        if _user_may_write(top, uid, gid):
            places.append(point)
    return tuple(sorted(set(places)))


def _user_may_write(info: os.stat_result, uid: int, gid: int) -> bool:
    mode = info.st_mode
    return bool(mode & stat.S_IWOTH or (info.st_uid == uid and mode & stat.S_IWUSR)
                or (info.st_gid == gid and mode & stat.S_IWGRP))


def outermost(places) -> list[str]:
    """The places that do not lie inside another one."""
    kept = []
    for place in sorted(places):
        if not covers(kept, place):
            kept.append(place)
    return kept


def covers(places, path) -> bool:
    """Whether `path` lies in one of `places` (a private tmpfs there would hide it)."""
    path = os.path.realpath(path)
    return any(path == p or path.startswith(p.rstrip("/") + "/") for p in places)


def work_folder(prefix: str, for_student_user: bool) -> Path:
    """A new folder for the grader's files, 0700 (chmod it to share it).

    In FLAPPY_WORK_DIR if it is set; else, for a local run, in the usual temporary folder,
    and under a student user in a folder of root's that no one else may write to
    (WORK_BASES), outside every place the student can write to, so that neither the sweep
    nor the private tmpfs touches it, and a student who fills /tmp cannot stop the grader
    from writing its own files.
    """
    # python -m grader names a folder of its own per problem, which it deletes after the problem
    # even if the pytest process that made these folders was killed.
    base = os.environ.get("FLAPPY_WORK_DIR") or (work_base() if for_student_user else None)
    return Path(tempfile.mkdtemp(prefix=prefix, dir=base))


def work_base() -> Path | None:
    """Where the grader's folders go under a student user: flappy-grader/ in the first of
    WORK_BASES that is root's alone (made 0755 so that the student can reach its tree and
    home there); None if there is none."""
    for base in WORK_BASES:
        info = os.stat(base) if os.path.isdir(base) else None
        if info and info.st_uid == 0 and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            folder = Path(base) / "flappy-grader"
            folder.mkdir(mode=0o755, exist_ok=True)
            folder.chmod(0o755)
            return folder
    return None


# ---- private namespaces ------------------------------------------------------------------

def enter_private_namespaces(places) -> None:
    """In a child before it runs the student process: private mount and IPC namespaces
    in which every outermost place is a fresh, capped tmpfs with the place's own mode and
    owner. Raises OSError where the kernel refuses."""
    libc = _libc()
    _check(libc.unshare(CLONE_NEWNS | CLONE_NEWIPC), "unshare")
    # Mounts made from here on must not reach the rest of the system.
    _check(libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount --make-rprivate /")
    for place in outermost(places):
        info = os.stat(place)
        options = (f"size={TMPFS_BYTES},nr_inodes={TMPFS_INODES},mode={info.st_mode & 0o7777:o},"
                   f"uid={info.st_uid},gid={info.st_gid}")
        _check(libc.mount(b"tmpfs", place.encode(), b"tmpfs", MS_NOSUID | MS_NODEV,
                          options.encode()), f"mount tmpfs on {place}")


def namespaces_allowed() -> bool:
    """Whether the student process runs in private namespaces here: the kernel lets root
    unshare, and FLAPPY_NAMESPACES=0 does not switch them off (to test the sweep alone)."""
    return os.environ.get("FLAPPY_NAMESPACES", "1") != "0" and unshare_works()


@functools.cache
def unshare_works() -> bool:
    """Whether root may make mount and IPC namespaces here: Linux, root, and a child that
    tries it succeeds (Docker's default profile refuses it)."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        return False
    probe = tempfile.mkdtemp(prefix="flappy-namespace-probe-")
    try:
        pid = os.fork()
        if pid == 0:  # only system calls here, then out
            try:
                enter_private_namespaces([probe])
                os._exit(0)
            except BaseException:
                os._exit(1)
        _, status = os.waitpid(pid, 0)
        return os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    finally:
        os.rmdir(probe)


# ---- the owner sweep ---------------------------------------------------------------------

class Budget:
    """The time one clean-up may spend deleting the trees it has put out of the student's
    reach (CLEANUP_SECONDS; FLAPPY_CLEANUP_SECONDS sets it, to test what happens when it
    runs out). Its clock starts at the first deletion: putting things out of reach, which
    must always finish, is not counted."""

    def __init__(self, seconds: float | None = None):
        self.seconds = CLEANUP_SECONDS if seconds is None else seconds
        self.deadline = None

    def left(self) -> bool:
        if self.deadline is None:
            self.deadline = time.monotonic() + self.seconds
        return time.monotonic() < self.deadline


def sweep(uid: int, places, budget: Budget | None = None, trees=(), also=()) -> list[str]:
    """Delete every file and folder of user `uid` in `places`, however deep, and the
    folders `trees` whole (the grader's, which hold the student's home), within `budget`
    (default: CLEANUP_SECONDS). Earlier clean-ups' leftovers in `also` go too.

    Call it only once every process of the user is dead. First everything is put out of
    the student's reach, however much there is: its files in the places are unlinked, and
    its folders there, and each tree, renamed into a folder that only root may open
    (`_out_of_reach`). Then those folders, and any that earlier clean-ups left, are
    deleted until the budget is spent (`_delete_tree`); what is left waits, out of reach,
    for the next clean-up.

    Returns:
        Notes on what could not be deleted or is left for later, for the results.
    """
    budget = budget or Budget()
    notes = []

    def hide(names_of):
        def act(fd: int) -> list[str]:
            _out_of_reach(fd, names_of(fd))
            return []
        return act

    for place in places:
        notes += _in_folder(place, hide(lambda fd: _entries_of(fd, uid)))
    parents = []
    for tree in trees:
        parent, name = os.path.split(os.path.abspath(tree))
        notes += _in_folder(parent, hide(lambda fd: [name] if _exists(fd, name) else []))
        parents.append(parent)
    for folder in dict.fromkeys([*places, *parents, *also]):
        notes += _in_folder(folder, lambda fd: _delete_leftovers(folder, fd, budget))
    return notes + survivors(uid, places)


def _exists(folder_fd: int, name: str) -> bool:
    try:
        os.lstat(name, dir_fd=folder_fd)
        return True
    except FileNotFoundError:
        return False


def survivors(uid: int, places) -> list[str]:
    """Notes on the entries of user `uid` still in `places` (none, once a sweep is done)."""
    notes = []
    for place in places:
        def count(fd: int) -> list[str]:
            left = len(_entries_of(fd, uid))
            return [f"entries of the student's left in {quoted(place, 'name')}: {left}"] if left else []
        notes += _in_folder(place, count)
    return notes


def remove_tree(path, budget: Budget | None = None) -> list[str]:
    """Delete the folder `path` and everything in it, however deep (the student's home,
    which lies outside the places that `sweep` knows). With a `budget` (under a student
    user) it is first put out of the student's reach, and what the budget leaves stays so,
    in `path`'s parent, for the next clean-up; without one (a local run: the caller's own
    folder, never a LEFTOVERS one that a student user's clean-up would take up) it is all
    deleted. Notes on what could not go.

    Where folders cannot be handled through descriptors (Windows), `shutil.rmtree` does:
    there no other user wrote in the folder, and depth is the caller's own doing.
    """
    if not FOLDERS_BY_DESCRIPTOR:
        shutil.rmtree(path, ignore_errors=True)
        return []
    parent, name = os.path.split(os.path.abspath(path))

    def remove(parent_fd: int) -> list[str]:
        if not _exists(parent_fd, name):
            return []
        if budget is None:
            if stat.S_ISDIR(os.lstat(name, dir_fd=parent_fd).st_mode):
                _delete_tree(parent_fd, name, Budget(math.inf))
            else:
                os.unlink(name, dir_fd=parent_fd)
            return []
        leftover = _out_of_reach(parent_fd, [name])
        if leftover is None or _delete_tree(parent_fd, leftover, budget):
            return []
        return [_left_for_later(os.path.join(parent, leftover), budget)]

    return _in_folder(parent, remove)


def _in_folder(folder: str, act) -> list[str]:
    """act(descriptor of `folder`), which returns notes; an error becomes a note too."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return []
    except OSError as err:
        return [f"the clean-up of {quoted(folder, 'name')} failed: {err.strerror}"]
    try:
        return act(fd) or []
    except OSError as err:
        return [f"the clean-up of {quoted(folder, 'name')} failed: {err.strerror}"]
    finally:
        os.close(fd)


def _entries_of(folder_fd: int, uid: int) -> list[str]:
    return [e.name for e in os.scandir(folder_fd) if e.stat(follow_symlinks=False).st_uid == uid]


def _out_of_reach(folder_fd: int, names: list[str]) -> str | None:
    """Put the entries `names` of the open folder out of the student's reach; the name of
    the folder that now holds what is left of them (LEFTOVERS...), or None if none does.

    Files are unlinked: that needs no room and frees some. One of the folders becomes the
    holding folder: root's and 0700 from now on, through its descriptor (no link can stand
    in for it), so that no new folder, and no free inode on a full disk, is needed. The
    other folders are renamed into it, and it is renamed to a LEFTOVERS name, which the
    next clean-up recognises should this one not finish. One call per entry, whatever lies
    below it: about what it cost the student to make them.
    """
    folders = []
    for name in names:
        if stat.S_ISDIR(os.lstat(name, dir_fd=folder_fd).st_mode):
            folders.append(name)
        else:
            os.unlink(name, dir_fd=folder_fd)
    if not folders:
        return None
    holder = os.open(folders[0], os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=folder_fd)
    try:
        if os.geteuid() == 0:
            os.fchown(holder, 0, 0)
        os.fchmod(holder, 0o700)
        fresh = itertools.count()
        for name in folders[1:]:
            os.rename(name, _free_name(holder, fresh), src_dir_fd=folder_fd, dst_dir_fd=holder)
    finally:
        os.close(holder)
    if folders[0].startswith(LEFTOVERS):
        return folders[0]
    while True:
        leftover = f"{LEFTOVERS}{secrets.token_hex(6)}"
        try:
            os.lstat(leftover, dir_fd=folder_fd)
        except FileNotFoundError:
            os.rename(folders[0], leftover, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
            return leftover


def _delete_leftovers(place: str, place_fd: int, budget: Budget) -> list[str]:
    """Delete the LEFTOVERS folders in a place (root's: the grader's own), within `budget`,
    or all of them, whatever the budget, while their file system is short of room: the
    grader's next files (a problem's log, results.json) may need it."""
    notes = []
    for entry in os.scandir(place_fd):
        if (entry.name.startswith(LEFTOVERS) and entry.is_dir(follow_symlinks=False)
                and entry.stat(follow_symlinks=False).st_uid == os.geteuid()):
            limit = Budget(math.inf) if short_of_room(place_fd) else budget
            if not _delete_tree(place_fd, entry.name, limit):
                notes.append(_left_for_later(os.path.join(place, entry.name), budget))
    return notes


def short_of_room(folder_fd: int) -> bool:
    """Whether the file system of the open folder has less than ROOM_INODES free inodes
    or ROOM_BYTES free bytes."""
    try:
        fs = os.fstatvfs(folder_fd)
    except OSError:
        return False
    return (fs.f_files > 0 and fs.f_favail < ROOM_INODES) or fs.f_bavail * fs.f_frsize < ROOM_BYTES


def _left_for_later(path: str, budget: Budget) -> str:
    return (f"the clean-up ran out of its {budget.seconds:g} s: what it had not deleted of "
            f"the student's is in {quoted(path, 'name')}, which only root may open, for a "
            f"later clean-up")


def _delete_tree(parent_fd: int, name: str, budget: Budget) -> bool:
    """Delete the folder `name` of the open folder (root's and 0700: see `_out_of_reach`)
    and all it holds, however deep, until `budget` is spent; whether it is gone.

    Nothing is walked by path, so no depth is too deep (past PATH_MAX), and nothing
    recurses: files and empty folders go where they are, and every other folder in it has
    its entries renamed up into it before it is removed, so the tree gets flatter, never
    deeper, until nothing is left. Stopped at any point, what is left is still one tree in
    this folder.
    """
    top = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=parent_fd)
    fresh = itertools.count()  # names for what is renamed into the top folder
    try:
        while left := os.listdir(top):  # an empty one goes whatever the budget
            for entry in left:
                if not budget.left():
                    return False
                if _removed_in_place(top, entry):
                    continue
                folder = os.open(entry, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=top)
                try:
                    for child in os.listdir(folder):
                        if not budget.left():
                            return False
                        if not _removed_in_place(folder, child):  # a folder with entries:
                            os.rename(child, _free_name(top, fresh), src_dir_fd=folder,
                                      dst_dir_fd=top)  # up one level, flatter, never deeper
                finally:
                    os.close(folder)
                os.rmdir(entry, dir_fd=top)
    finally:
        os.close(top)
    os.rmdir(name, dir_fd=parent_fd)
    return True


def _removed_in_place(folder_fd: int, name: str) -> bool:
    """Unlink the entry `name` of the open folder, or remove it if it is an empty folder;
    whether it is gone (False: a folder that holds entries)."""
    if not stat.S_ISDIR(os.lstat(name, dir_fd=folder_fd).st_mode):
        os.unlink(name, dir_fd=folder_fd)
        return True
    try:
        os.rmdir(name, dir_fd=folder_fd)
        return True
    except OSError as err:
        if err.errno not in (errno.ENOTEMPTY, errno.EEXIST):
            raise
        return False


def _free_name(folder_fd: int, names) -> str:
    """A name from `names` that no entry of the folder has (its own entries may be numbers)."""
    while True:
        name = str(next(names))
        try:
            os.lstat(name, dir_fd=folder_fd)
        except FileNotFoundError:
            return name


def remove_ipc(uid: int) -> list[str]:
    """Remove the SysV shared memory, semaphores and message queues user `uid` made or owns.
    (POSIX message queues are files of an mqueue file system: `sweep` deletes those.)"""
    libc, notes = _libc(), []
    for table, call in IPC_TABLES.items():
        try:
            lines = Path(f"/proc/sysvipc/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        header = Path(f"/proc/sysvipc/{table}").read_text().split("\n", 1)[0].split()
        for line in lines:
            row = dict(zip(header, line.split()))
            if str(uid) in (row.get("uid"), row.get("cuid")):
                ipc_id = int(row[header[1]])  # shmid, semid or msqid
                args = (ipc_id, 0, IPC_RMID) if call == "semctl" else (ipc_id, IPC_RMID, None)
                if getattr(libc, call)(*args) != 0:
                    notes.append(f"the clean-up could not remove a SysV {table} object "
                                 f"({os.strerror(ctypes.get_errno())})")
    return notes


def remove_hidden_message_queues(uid: int) -> list[str]:
    """POSIX message queues of user `uid` where no mqueue file system is mounted to show
    them (`sweep` deletes them where one is): a child mounts one in a mount namespace of
    its own, which root may do here but not in Docker (there /dev/mqueue is mounted)."""
    if any(fstype == "mqueue" for _, fstype, _ in _mounts()) or not unshare_works():
        return []
    view = tempfile.mkdtemp(prefix="flappy-mqueue-")
    try:
        pid = os.fork()
        if pid == 0:  # only system calls here, then out
            try:
                libc = _libc()
                _check(libc.unshare(CLONE_NEWNS), "unshare")
                _check(libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount")
                _check(libc.mount(b"mqueue", view.encode(), b"mqueue", 0, None), "mount mqueue")
                os._exit(1 if sweep(uid, [view]) else 0)
            except BaseException:
                os._exit(1)
        _, status = os.waitpid(pid, 0)
    finally:
        os.rmdir(view)
    ok = os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    return [] if ok else ["the clean-up could not remove the student's POSIX message queues"]


# ---- kernel keys ---------------------------------------------------------------------------
# A key the student adds to its user keyring, its user session keyring or its persistent
# keyring outlives its processes (a persistent keyring by up to 3 days). The student
# process cannot make any (`refuse_key_calls`), and what it made anyway goes after every
# problem (`remove_keys`).
KEY_SYSCALLS = {  # machine: [(audit architecture, (add_key, request_key, keyctl)), ...]
    "x86_64": [(0xC000003E, (248, 249, 250)),   # and x32 code: these with X32_BIT set
               (0x40000003, (286, 287, 288))],  # 32-bit code on a 64-bit kernel
    "aarch64": [(0xC00000B7, (217, 218, 219))],
}
X32_BIT = 0x40000000
SECCOMP_RET_ALLOW, SECCOMP_RET_EPERM = 0x7FFF0000, 0x00050000 | 1  # ERRNO | EPERM
PR_SET_NO_NEW_PRIVS, PR_SET_SECCOMP, SECCOMP_MODE_FILTER = 38, 22, 2
KEYCTL_GET_KEYRING_ID, KEYCTL_CLEAR, KEYCTL_INVALIDATE, KEYCTL_GET_PERSISTENT = 0, 7, 21, 22
KEY_SPEC_PROCESS_KEYRING, KEY_SPEC_USER_KEYRING, KEY_SPEC_USER_SESSION_KEYRING = -2, -4, -5


def key_filter(machine: str) -> list[tuple[int, int, int, int]]:
    """The seccomp program that refuses the key calls on `machine`, as classic BPF
    instructions (code, jump if true, jump if false, k). For each architecture the
    kernel may be called with: load it; if it matches, load the call's number and refuse
    the three key calls; allow everything else."""
    ld_abs, jeq, ret, and_k = 0x20, 0x15, 0x06, 0x54
    source = []  # (code, k, label to jump to if true, if false), or a label
    for n, (arch, numbers) in enumerate(KEY_SYSCALLS[machine]):
        source += [(ld_abs, 4, None, None), (jeq, arch, None, f"next{n}"),  # seccomp_data.arch
                   (ld_abs, 0, None, None)]                                 # seccomp_data.nr
        if arch == 0xC000003E:
            source.append((and_k, 0xFFFFFFFF & ~X32_BIT, None, None))
        source += [(jeq, nr, "refuse", None) for nr in numbers]
        source += [(ret, SECCOMP_RET_ALLOW, None, None), f"next{n}"]
    source += [(ret, SECCOMP_RET_ALLOW, None, None), "refuse", (ret, SECCOMP_RET_EPERM, None, None)]
    at, index = {}, 0
    for item in source:
        if isinstance(item, str):
            at[item] = index
        else:
            index += 1
    program = []
    for item in source:
        if not isinstance(item, str):
            code, k, true, false = item
            here = len(program) + 1  # jumps count from the next instruction
            program.append((code, at[true] - here if true else 0,
                            at[false] - here if false else 0, k))
    return program


def refuse_key_calls() -> bool:
    """In a child before it runs the student process: make add_key, request_key and keyctl
    fail with EPERM in it and in everything it starts (a seccomp filter, as in Docker's
    default profile), and let nothing it runs gain privileges (no_new_privs: no setuid
    program). Whether the filter is in place (not on other systems and machines)."""
    if not sys.platform.startswith("linux") or platform.machine() not in KEY_SYSCALLS:
        return False

    class Instruction(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte),
                    ("k", ctypes.c_uint32)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Instruction))]

    instructions = key_filter(platform.machine())
    table = (Instruction * len(instructions))(*[Instruction(*i) for i in instructions])
    program = Program(len(instructions), table)
    libc, ulong = _libc(), ctypes.c_ulong
    return (libc.prctl(PR_SET_NO_NEW_PRIVS, ulong(1), ulong(0), ulong(0), ulong(0)) == 0 and
            libc.prctl(PR_SET_SECCOMP, ulong(SECCOMP_MODE_FILTER), ctypes.byref(program),
                       ulong(0), ulong(0)) == 0)


def _keyctl(libc, *args: int) -> int:
    number = KEY_SYSCALLS.get(platform.machine(), [(0, (0, 0, -1))])[0][1][2]
    return libc.syscall(ctypes.c_long(number), *(ctypes.c_long(a) for a in args))


def remove_keys(uid: int, gid: int) -> list[str]:
    """Remove the kernel keys of user `uid`: a child becomes the user, empties its user,
    user session and persistent keyrings and invalidates them, so that nothing in them
    outlives the problem (where the student process could make keys at all). Linux only."""
    if not sys.platform.startswith("linux") or platform.machine() not in KEY_SYSCALLS \
            or not os.path.exists("/proc/key-users"):
        return []
    pid = os.fork()
    if pid == 0:  # only system calls here, then out
        try:
            os.setgroups([])
            os.setgid(gid)
            os.setuid(uid)
            libc = _libc()
            # Found without being made: a keyring that does not exist stays so.
            rings = [_keyctl(libc, KEYCTL_GET_KEYRING_ID, spec, 0)
                     for spec in (KEY_SPEC_USER_KEYRING, KEY_SPEC_USER_SESSION_KEYRING)]
            with open("/proc/keys") as keys:
                if f"_persistent.{uid}:" in keys.read():
                    rings.append(_keyctl(libc, KEYCTL_GET_PERSISTENT, uid,
                                         KEY_SPEC_PROCESS_KEYRING))
            for ring in (r for r in rings if r > 0):
                _keyctl(libc, KEYCTL_CLEAR, ring)
                _keyctl(libc, KEYCTL_INVALIDATE, ring)
        finally:
            os._exit(0)
    os.waitpid(pid, 0)
    for _ in range(100):  # the kernel collects invalidated keys a moment later
        left = keys_of(uid)
        if not left:
            return []
        time.sleep(0.01)
    return [f"the clean-up could not remove {left} kernel keys of the student's"]


def keys_of(uid: int) -> int:
    """How many kernel keys user `uid` owns (/proc/key-users; 0 where there is none)."""
    try:
        with open("/proc/key-users") as users:
            for line in users:
                owner, _, rest = line.partition(":")
                if owner.strip() == str(uid):
                    return int(rest.split()[1].split("/")[0])
    except OSError:
        pass
    return 0


def clean_up(uid: int, gid: int, trees=(), budget: Budget | None = None) -> list[str]:
    """Delete everything user `uid` (group `gid`) left, once all its processes are dead:
    files and folders in the places it can write to, the folders `trees` (the grader's,
    which hold its home) whole, SysV IPC objects, POSIX message queues, kernel keys.
    Deleting trees stops when `budget` (CLEANUP_SECONDS) is spent; what is left is out
    of the student's reach, and the next clean-up goes on with it. Never raises: what goes
    wrong becomes a note for the results."""
    notes = []
    places = writable_places(uid, gid)
    budget = budget or Budget()
    base = work_base() if os.geteuid() == 0 else None
    steps = (lambda: sweep(uid, places, budget, trees, [str(base)] if base else []),
             lambda: remove_ipc(uid), lambda: remove_hidden_message_queues(uid),
             lambda: remove_keys(uid, gid))
    for step in steps:
        try:
            notes += step()
        except Exception as err:  # the results must be written whatever happened here
            notes.append(f"the clean-up failed ({type(err).__name__}: "
                         f"{quoted(str(err), 'error')}); grading went on")
    return notes

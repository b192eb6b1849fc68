"""Nothing a student user makes outlives its problem: files, folders, IPC objects.

A student process may write only where its user may: the world-writable folders (/tmp,
/var/tmp, /dev/shm, /run/lock, ... found by a scan, not by a list) and what it makes in
them. Two ways make sure that nothing stays, chosen at run time:

- **Private namespaces**, where the kernel lets root unshare (Linux as root with
  CAP_SYS_ADMIN; Docker's default profile refuses it, so assume Gradescope does not):
  the student process runs in a mount and an IPC namespace of its own, in which every
  such folder is a fresh tmpfs capped at TMPFS_BYTES and TMPFS_INODES. What it writes
  there, its SysV IPC objects and its POSIX message queues vanish with its last process.
- **The owner sweep**, everywhere else: after every problem, once every process of the
  user is dead, every file and folder the user owns in those folders is deleted however
  deep it lies, and so are its SysV IPC objects and message queues.

The grader's own folders (the student tree, the student's home, the trusted side's files)
lie outside those folders (`work_folder`), so that neither way touches them.
FLAPPY_NAMESPACES=0 switches the namespaces off, to test the sweep where they would run.
"""

from __future__ import annotations

import ctypes
import functools
import itertools
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

# Pseudo file systems that hold no files a user can leave behind.
PSEUDO_FILE_SYSTEMS = {"proc", "sysfs", "cgroup", "cgroup2", "devpts", "debugfs", "tracefs",
                       "securityfs", "pstore", "bpf", "configfs", "fusectl", "binfmt_misc",
                       "autofs", "hugetlbfs", "nsfs", "rpc_pipefs", "selinuxfs", "efivarfs"}
TMPFS_BYTES = 64 << 20     # per private tmpfs: more than a task needs, less than a full disk
TMPFS_INODES = 20_000      # per private tmpfs: files and folders
SWEEP_LIMIT = 1_000_000    # entries one sweep deletes at most, so that it always ends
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
    # tools.grade names a folder of its own per problem, which it deletes after the problem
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

def sweep(uid: int, places, limit: int = SWEEP_LIMIT) -> list[str]:
    """Delete every file and folder of user `uid` in `places`, however deep.

    Call it only once every process of the user is dead. See `_delete_entries` for how.

    Returns:
        Notes on what could not be deleted, for the results (empty if all went).
    """
    notes = []
    for place in places:
        try:
            place_fd = os.open(place, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            theirs = [e.name for e in os.scandir(place_fd)
                      if e.stat(follow_symlinks=False).st_uid == uid]
            if theirs:
                notes += _delete_entries(place, place_fd, theirs, limit)
        except OSError as err:
            notes.append(f"the clean-up of {place} failed: {err.strerror}")
        finally:
            os.close(place_fd)
    return notes


def remove_tree(path, limit: int = SWEEP_LIMIT) -> list[str]:
    """Delete the folder `path` and everything in it, however deep (the student's home,
    which lies outside the places that `sweep` knows). Notes on what could not go.

    Where folders cannot be handled through descriptors (Windows), `shutil.rmtree` does:
    there no other user wrote in the folder, and depth is the caller's own doing.
    """
    if not FOLDERS_BY_DESCRIPTOR:
        shutil.rmtree(path, ignore_errors=True)
        return []
    parent, name = os.path.split(os.path.abspath(path))
    try:
        parent_fd = os.open(parent, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError as err:
        return [f"the clean-up of {path} failed: {err.strerror}"]
    try:
        return _delete_entries(parent, parent_fd, [name], limit)
    except OSError as err:
        return [f"the clean-up of {path} failed: {err.strerror}"]
    finally:
        os.close(parent_fd)


def _delete_entries(place: str, place_fd: int, names: list[str], limit: int) -> list[str]:
    """Delete the entries `names` of the folder `place` (open as `place_fd`), however deep.

    Nothing is walked by path, so no depth is too deep (past PATH_MAX), and nothing
    recurses. Files go first: unlinking needs no room and frees some. One of the folders
    then becomes the staging folder (root's from now on, so that no new folder, and no free
    inode on a full disk, is needed): the other folders are renamed into it, and every
    folder in it has its entries renamed up into it too before it is removed, so the tree
    gets flatter, never deeper, until nothing is left.
    """
    stopped = [f"the clean-up of {place} stopped after {limit} entries; some of the "
               f"student's files are left"]
    folders = []
    for done, name in enumerate(names):
        if done == limit:
            return stopped
        if stat.S_ISDIR(os.lstat(name, dir_fd=place_fd).st_mode):
            folders.append(name)
        else:
            os.unlink(name, dir_fd=place_fd)
    if not folders:
        return []
    staging = folders[0]
    # Through the open folder, never its name again: no link can stand in for it.
    stage_fd = os.open(staging, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW, dir_fd=place_fd)
    fresh = itertools.count()  # names for what is renamed into the staging folder
    try:
        if os.geteuid() == 0:
            os.fchown(stage_fd, 0, 0)
        os.fchmod(stage_fd, 0o700)
        for name in folders[1:]:
            os.rename(name, _free_name(stage_fd, fresh), src_dir_fd=place_fd, dst_dir_fd=stage_fd)
        done = len(names)
        while done < limit:
            left = os.listdir(stage_fd)
            if not left:
                break
            for name in left:
                done += 1
                if not stat.S_ISDIR(os.lstat(name, dir_fd=stage_fd).st_mode):
                    os.unlink(name, dir_fd=stage_fd)
                    continue
                folder_fd = os.open(name, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW,
                                    dir_fd=stage_fd)
                try:
                    inside = os.listdir(folder_fd)
                    for child in inside:  # up one level: the tree gets flatter, never deeper
                        os.rename(child, _free_name(stage_fd, fresh), src_dir_fd=folder_fd,
                                  dst_dir_fd=stage_fd)
                finally:
                    os.close(folder_fd)
                if not inside:
                    os.rmdir(name, dir_fd=stage_fd)
        else:
            return stopped
    finally:
        os.close(stage_fd)
    os.rmdir(staging, dir_fd=place_fd)
    return []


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


def clean_up(uid: int, gid: int) -> list[str]:
    """Delete everything user `uid` (group `gid`) left, once all its processes are dead:
    files and folders in the places it can write to, SysV IPC objects, POSIX message
    queues. Its home, among the grader's folders, goes with them (tools.grade removes the
    problem's folder). Never raises: what goes wrong becomes a note for the results."""
    notes = []
    places = writable_places(uid, gid)
    steps = (lambda: sweep(uid, places), lambda: remove_ipc(uid),
             lambda: remove_hidden_message_queues(uid))
    for step in steps:
        try:
            notes += step()
        except Exception as err:  # the results must be written whatever happened here
            notes.append(f"the clean-up failed ({type(err).__name__}: {err}); grading went on")
    return notes

"""Nothing a student user makes outlives its problem: files, folders, IPC objects, keys.

A student process may write only where its user may: the world-writable folders (/tmp,
/var/tmp, /dev/shm, /run/lock, ... found by a scan, not by a list), what it makes in
them, and the folders its user owns (a home), whatever their mode, for the owner may chmod
them back. Before a grading, whatever the user owns anywhere on the machine goes
(`clean_up_before_grading`). Two ways make sure that nothing stays, chosen at run time:

- **Private namespaces**, where the kernel lets root unshare (Linux as root with
  CAP_SYS_ADMIN; Docker's default profile refuses it, so assume Gradescope does not):
  the student process runs in a mount, an IPC and a network namespace of its own, in
  which every such folder, its home included, is a fresh tmpfs capped at TMPFS_BYTES and
  TMPFS_INODES. What it writes there, its SysV IPC objects, its POSIX message queues and
  its closed connections vanish with its last process.
- **The owner sweep**, always, and alone where unsharing is refused: after every problem,
  once every process of the user is dead, everything the user owns in those folders, and
  the grader's folder that holds its home, is put out of its reach at once and then
  deleted however deep it lies, for as long as the clean-up's budget (CLEANUP_SECONDS)
  lasts; what is left waits, out of reach, for the next clean-up. Its own folders get
  their modes back (`restore_modes`). Its SysV IPC objects and message queues go too.

Its kernel keys and network sockets cannot be made (a seccomp filter in the student
process: staff/grading/kernel_objects.py), and keys made anyway go after every problem. The
grader's own folders (the student tree, the student's home, the trusted side's files) lie
outside those folders (`work_folder`), so that neither way touches them but on purpose.
FLAPPY_NAMESPACES=0 switches the namespaces off, to test the sweep where they would run;
FLAPPY_CLEANUP_SECONDS sets the budget.
"""

from __future__ import annotations

import errno
import itertools
import math
import os
import secrets
import shutil
import stat
import tempfile
import time

from staff.grading.kernel_objects import remove_ipc, remove_keys
from staff.grading.places import (CLONE_NEWNS, MS_PRIVATE, MS_REC, SEARCH_SECONDS, c_library,
                                checked, mounts, own_folders, owned_anywhere, unshare_works,
                                work_base, writable_places)
from grader.trusted.quoting import quoted

# Seconds one clean-up may spend deleting what it has put out of the student's reach; the
# rest waits for the next clean-up (Budget). Three problems' clean-ups then cost a grading
# under 10 s more than an honest one, however much the student made (the staff notes).
CLEANUP_SECONDS = float(os.environ.get("FLAPPY_CLEANUP_SECONDS", "2"))
LEFTOVERS = ".flappy-leftovers-"  # the name of a folder of what a clean-up did not finish
# Below this much free room on their file system, leftovers are deleted whatever the budget.
ROOM_INODES, ROOM_BYTES = 10_000, 256 << 20
# What the deletions need: entries found relative to an open folder (POSIX, not Windows).
FOLDERS_BY_DESCRIPTOR = (all(hasattr(os, name) for name in ("geteuid", "fchown", "fchmod",
                                                             "O_DIRECTORY", "O_NOFOLLOW"))
                         and os.unlink in os.supports_dir_fd)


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


def sweep(uid: int, places, budget: Budget | None = None, trees=(), also=(),
          keep=()) -> list[str]:
    """Delete every file and folder of user `uid` in `places`, however deep, but the
    paths `keep` (its own folders, emptied as places of their own), and the folders
    `trees` whole (the grader's, which hold the student's home), within `budget`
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
        notes += _in_folder(place, hide(lambda fd: [
            name for name in _entries_of(fd, uid) if os.path.join(place, name) not in keep]))
    parents = []
    for tree in trees:
        parent, name = os.path.split(os.path.abspath(tree))
        notes += _in_folder(parent, hide(lambda fd: [name] if _exists(fd, name) else []))
        parents.append(parent)
    for folder in dict.fromkeys([*places, *parents, *also]):
        notes += _in_folder(folder, lambda fd: _delete_leftovers(folder, fd, budget))
    return notes + survivors(uid, places, keep)


def _exists(folder_fd: int, name: str) -> bool:
    try:
        os.lstat(name, dir_fd=folder_fd)
        return True
    except FileNotFoundError:
        return False


def survivors(uid: int, places, keep=()) -> list[str]:
    """Notes on the entries of user `uid` still in `places`, but the paths `keep` (none,
    once a sweep is done)."""
    notes = []
    for place in places:
        def count(fd: int) -> list[str]:
            left = len([name for name in _entries_of(fd, uid)
                        if os.path.join(place, name) not in keep])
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


def remove_hidden_message_queues(uid: int) -> list[str]:
    """POSIX message queues of user `uid` where no mqueue file system is mounted to show
    them (`sweep` deletes them where one is): a child mounts one in a mount namespace of
    its own, which root may do here but not in Docker (there /dev/mqueue is mounted)."""
    if any(fstype == "mqueue" for _, fstype, _ in mounts()) or not unshare_works():
        return []
    view = tempfile.mkdtemp(prefix="flappy-mqueue-")
    try:
        pid = os.fork()
        if pid == 0:  # only system calls here, then out
            try:
                libc = c_library()
                checked(libc.unshare(CLONE_NEWNS), "unshare")
                checked(libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount")
                checked(libc.mount(b"mqueue", view.encode(), b"mqueue", 0, None), "mount mqueue")
                os._exit(1 if sweep(uid, [view]) else 0)
            except BaseException:
                os._exit(1)
        _, status = os.waitpid(pid, 0)
    finally:
        os.rmdir(view)
    ok = os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    return [] if ok else ["the clean-up could not remove the student's POSIX message queues"]


def clean_up(uid: int, gid: int, trees=(), budget: Budget | None = None) -> list[str]:
    """Delete everything user `uid` (group `gid`) left, once all its processes are dead:
    files and folders in the places it can write to, the folders `trees` (the grader's,
    which hold its home) whole, SysV IPC objects, POSIX message queues, kernel keys; and
    give its own folders back the modes they had before any student code ran. Deleting
    trees stops when `budget` (CLEANUP_SECONDS) is spent; what is left is out of the
    student's reach, and the next clean-up goes on with it. Never raises: what goes wrong,
    and what was found where the student code had no business writing, becomes a note
    for the results."""
    places = writable_places(uid, gid)
    budget = budget or Budget()
    base = work_base() if os.geteuid() == 0 else None
    return _steps([lambda: found_in_own_folders(uid, gid),
                   lambda: sweep(uid, places, budget, trees, [str(base)] if base else []),
                   lambda: restore_modes(uid, gid),
                   lambda: remove_ipc(uid), lambda: remove_hidden_message_queues(uid),
                   lambda: remove_keys(uid, gid)])


def clean_up_before_grading(uid: int, gid: int) -> list[str]:
    """Before any student code runs: delete whatever user `uid` owns anywhere on the
    machine (what a killed grading, or anyone, left where later code could load it), and
    its IPC objects and keys, once `kill_user` has left no process of it. Notes on what
    was found, for the results; never raises."""
    def search() -> list[str]:
        found, finished = owned_anywhere(uid)
        notes = [] if finished else [f"the search for the student user's files stopped after "
                                     f"{SEARCH_SECONDS:g} s; files it did not reach may remain"]
        own = own_folders(uid, gid)  # kept (a home, say), and emptied
        strays = [path for path in found if path not in own]
        if strays:
            shown = ", ".join(quoted(path, "name") for path in strays[:3])
            notes.append(f"before grading, the student user owned {len(strays)} files or "
                         f"folders (e.g. {shown}), left by an earlier grading or by someone "
                         f"else; they were deleted")
        notes += found_in_own_folders(uid, gid)
        folders = sorted({os.path.dirname(path) for path in strays} | own.keys())
        return notes + sweep(uid, folders, Budget(math.inf), keep=own.keys())

    return _steps([search, lambda: restore_modes(uid, gid), lambda: remove_ipc(uid),
                   lambda: remove_hidden_message_queues(uid), lambda: remove_keys(uid, gid)])


def _steps(steps) -> list[str]:
    """Run each step, which returns notes; one that raises becomes a note too."""
    notes = []
    for step in steps:
        try:
            notes += step()
        except Exception as err:  # the results must be written whatever happened here
            notes.append(f"the clean-up failed ({type(err).__name__}: "
                         f"{quoted(str(err), 'error')}); grading went on")
    return notes


def found_in_own_folders(uid: int, gid: int) -> list[str]:
    """Notes on the entries user `uid` has in folders of its own (its home, say), which no
    honest student code writes to (its HOME is the grader's folder): the sweep deletes
    them, as it deletes those in the world-writable places, which are not noted."""
    notes = []
    for place in own_folders(uid, gid):
        def count(fd: int) -> list[str]:
            made = len(_entries_of(fd, uid))
            return [f"the student user had {made} files or folders in "
                    f"{quoted(place, 'name')}, a folder of its own; they were deleted"
                    ] if made else []
        notes += _in_folder(place, count)
    return notes


def restore_modes(uid: int, gid: int) -> list[str]:
    """Give every folder user `uid` owns among its places the mode (and owner) it had
    when they were found (`own_folders`), so that a folder it made read-only to keep
    files from the sweep is a place like any other for the next grading; notes on each."""
    notes = []
    for place, (mode, owner, group) in own_folders(uid, gid).items():
        try:
            fd = os.open(place, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:
            continue  # gone: nothing to load from it
        try:
            info = os.fstat(fd)
            if (stat.S_IMODE(info.st_mode), info.st_uid, info.st_gid) != (mode, owner, group):
                os.fchown(fd, owner, group)
                os.fchmod(fd, mode)
                notes.append(f"the student code changed the mode of {quoted(place, 'name')}, "
                             f"a folder its user owns, to {stat.S_IMODE(info.st_mode):o}; it "
                             f"is {mode:o} again")
        finally:
            os.close(fd)
    return notes

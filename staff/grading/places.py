"""Where a student user may write, what it owns anywhere, and the private namespaces that
cover those places with a capped tmpfs of its own and give it a network of its own
(staff/grading/cleanup.py says why and when).
"""

from __future__ import annotations

import ctypes
import fcntl
import functools
import os
import socket
import stat
import struct
import sys
import tempfile
import time
from pathlib import Path


# Pseudo file systems that hold no files a user can leave behind.
PSEUDO_FILE_SYSTEMS = {"proc", "sysfs", "cgroup", "cgroup2", "devpts", "debugfs", "tracefs",
                       "securityfs", "pstore", "bpf", "configfs", "fusectl", "binfmt_misc",
                       "autofs", "hugetlbfs", "nsfs", "rpc_pipefs", "selinuxfs", "efivarfs"}


TMPFS_BYTES = 64 << 20     # per private tmpfs: more than a task needs, less than a full disk


TMPFS_INODES = 20_000      # per private tmpfs: files and folders


# Seconds the search of every file system for the student user's files may take, once per
# grading, before any student code runs (`owned_anywhere`).
SEARCH_SECONDS = 20.0


# Folders that are root's, not writable by anyone else, and that every user may pass
# through: where the grader's folders go under a student user (the first that exists).
WORK_BASES = ("/var/lib", "/run", "/var/cache", "/opt")


CLONE_NEWNS, CLONE_NEWIPC, CLONE_NEWNET = 0x00020000, 0x08000000, 0x40000000


SIOCGIFFLAGS, SIOCSIFFLAGS, IFF_UP = 0x8913, 0x8914, 0x1  # a network interface's flags


MS_RDONLY, MS_NOSUID, MS_NODEV, MS_REC, MS_PRIVATE = 1, 2, 4, 16384, 1 << 18


def c_library():
    """The C library, for the calls Python has no function for."""
    return ctypes.CDLL(None, use_errno=True)


def checked(result: int, what: str) -> None:
    """Raise OSError, with `what` and errno's words, unless a C call returned 0."""
    if result != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def mounts() -> list[tuple[str, str, list[str]]]:
    """(mount point, file system type, options) of every mount this process sees."""
    mounts = []
    with open("/proc/self/mounts") as table:
        for line in table:
            _, point, fstype, options = line.split()[:4]
            mounts.append((point.encode().decode("unicode_escape"), fstype, options.split(",")))
    return mounts


@functools.cache
def writable_places(uid: int, gid: int) -> tuple[str, ...]:
    """Every folder user `uid` (group `gid`, no others) can reach and create entries in,
    on the writable file systems: world-writable, its group's and writable so, or its own
    whatever its mode (the owner may chmod it back: a home made 0500 holds files still).

    One scan of the file systems, made before any student code runs (the student user can
    add places only inside these, where its own entries go anyway). Directories whose link
    count says they hold no subfolders are not listed, which skips most of a Python
    installation (0.3 s for 180,000 entries here).
    """
    places = []
    for point, top in _file_systems():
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
                        # 2 links: "." and its parent's entry, no subfolders. A folder the
                        # user cannot pass through (a clean-up's leftovers) holds no place.
                        if info.st_nlink != 2 and _user_may_enter(info, uid, gid):
                            stack.append(entry.path)
            except OSError:
                continue
        if _user_may_write(top, uid, gid):
            places.append(point)
    return tuple(sorted(set(places)))


@functools.cache
def own_folders(uid: int, gid: int) -> dict[str, tuple[int, int, int]]:
    """The places of `writable_places` that user `uid` owns, with the (mode, owner, group)
    each had when first asked for, before any student code ran (python -m grader asks
    first): what `restore_modes` gives back."""
    found = {}
    for place in writable_places(uid, gid):
        try:
            info = os.lstat(place)
        except OSError:
            continue
        if info.st_uid == uid:
            found[place] = (stat.S_IMODE(info.st_mode), info.st_uid, info.st_gid)
    return found


def _file_systems():
    """(its mount point, the lstat of that) for each writable file system that can hold
    files, each once, bind mounts and all."""
    seen = set()
    for point, fstype, options in mounts():
        if fstype in PSEUDO_FILE_SYSTEMS or "rw" not in options:
            continue
        try:
            top = os.lstat(point)
        except OSError:
            continue
        if (top.st_dev, top.st_ino) not in seen:
            seen.add((top.st_dev, top.st_ino))
            yield point, top


def owned_anywhere(uid: int, seconds: float = SEARCH_SECONDS) -> tuple[list[str], bool]:
    """Every file and folder of user `uid` on the writable file systems, wherever it lies
    and whatever its mode: those a grading killed before its clean-up left, and those put
    where the places of `writable_places` do not reach (a file of its own in a folder it
    may no longer write to). One walk of every entry, within `seconds` (about 4 s for
    500,000 entries here): (the paths found, whether the walk finished). Its own folders'
    contents are not walked: the sweep deletes them whole.
    """
    found, deadline = [], time.monotonic() + seconds
    for point, top in _file_systems():
        stack = [point]
        while stack:
            if time.monotonic() > deadline:
                return found, False
            try:
                with os.scandir(stack.pop()) as entries:
                    for entry in entries:
                        info = entry.stat(follow_symlinks=False)
                        if info.st_uid == uid:
                            found.append(entry.path)
                        elif stat.S_ISDIR(info.st_mode) and info.st_dev == top.st_dev:
                            stack.append(entry.path)
            except OSError:
                continue
    return found, True


def _user_may_enter(info: os.stat_result, uid: int, gid: int) -> bool:
    mode = info.st_mode
    return bool(mode & stat.S_IXOTH or info.st_uid == uid
                or (info.st_gid == gid and mode & stat.S_IXGRP))


def _user_may_write(info: os.stat_result, uid: int, gid: int) -> bool:
    mode = info.st_mode
    return bool(mode & stat.S_IWOTH or info.st_uid == uid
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


def stale_folders(base: Path) -> list[Path]:
    """The flappy-* folders in `base` (`work_base`) whose maker is no longer running: what a
    grading that was killed left, the submitted files among them."""
    stale = []
    for path in base.glob("flappy-*-*"):
        pid = next((int(part) for part in path.name.split("-") if part.isdigit()), None)
        if pid is None or not _running(pid):
            stale.append(path)
    return sorted(stale)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's: running
        pass
    return True


def work_base() -> Path | None:
    """Where the grader's folders go under a student user: flappy-grader/ in the first of
    WORK_BASES that is root's alone (made 0711: the student can reach its tree and home
    there by their names, and list nothing, neither its own folders nor those a killed
    grading left); None if there is none."""
    for base in WORK_BASES:
        info = os.stat(base) if os.path.isdir(base) else None
        if info and info.st_uid == 0 and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            folder = Path(base) / "flappy-grader"
            folder.mkdir(mode=0o711, exist_ok=True)
            folder.chmod(0o711)
            return folder
    return None


def enter_private_namespaces(places, hidden=()) -> None:
    """In a child before it runs the student process: private mount, IPC and network
    namespaces in which every outermost place is a fresh, capped tmpfs with the place's
    own mode and owner, every folder of `hidden` (the reference the grader grades against)
    an empty, read-only one, and the only network a loopback of its own. Raises OSError
    where the kernel refuses.

    A network of its own: no socket of the machine's (another grading's TIME_WAIT
    connections in /proc/net/tcp, which a later grading could read) is seen, none of its
    own outlives it, and it reaches nothing. Its own PIDs and /proc: grader/sandboxed/server.py.
    """
    libc = c_library()
    checked(libc.unshare(CLONE_NEWNS | CLONE_NEWIPC | CLONE_NEWNET), "unshare")
    # Mounts made from here on must not reach the rest of the system.
    checked(libc.mount(None, b"/", None, MS_REC | MS_PRIVATE, None), "mount --make-rprivate /")
    for place in outermost(places):
        info = os.stat(place)
        options = (f"size={TMPFS_BYTES},nr_inodes={TMPFS_INODES},mode={info.st_mode & 0o7777:o},"
                   f"uid={info.st_uid},gid={info.st_gid}")
        checked(libc.mount(b"tmpfs", place.encode(), b"tmpfs", MS_NOSUID | MS_NODEV,
                          options.encode()), f"mount tmpfs on {place}")
    for folder in hidden:
        checked(libc.mount(b"tmpfs", str(folder).encode(), b"tmpfs",
                           MS_RDONLY | MS_NOSUID | MS_NODEV, b"size=4096,nr_inodes=1,mode=755"),
                f"mount tmpfs on {folder}")
    loopback_up()


def loopback_up() -> None:
    """Bring up the loopback interface of this process's network namespace (a new one's
    is down)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        request = struct.pack("16sH22x", b"lo", 0)  # struct ifreq: a name, then its flags
        flags = struct.unpack("16sH22x", fcntl.ioctl(sock, SIOCGIFFLAGS, request))[1]
        fcntl.ioctl(sock, SIOCSIFFLAGS, struct.pack("16sH22x", b"lo", flags | IFF_UP))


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

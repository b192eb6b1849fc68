"""What a student user leaves behind, found and deleted (staff/grading/cleanup.py). The sweep's
tests need root, to own files as another user."""

import ctypes
import os
import pwd
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

pytest.importorskip("staff.grading", reason="root grading's own tests: the staff copy has it")

from grader.trusted.assignment import ROOT  # noqa: E402  (after the skip: staff.grading below)
from staff.grading.cleanup import Budget, remove_tree, survivors, sweep
from staff.grading.kernel_objects import KEY_SYSCALLS, keys_of, remove_keys
from staff.grading.places import covers, outermost, work_base, writable_places
from grader.trusted.launch import work_folder

needs_root = pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                                reason="needs root, to make files another user owns")
NOBODY = 65534


def deep_tree(top: str, levels: int, owner: int) -> None:
    """top/abc/abc/... `levels` deep, past PATH_MAX, with a file at the bottom; all `owner`'s."""
    folder = os.open(top, os.O_RDONLY)
    for _ in range(levels):
        os.mkdir("abc", dir_fd=folder)
        os.chown("abc", owner, owner, dir_fd=folder)
        inner = os.open("abc", os.O_RDONLY, dir_fd=folder)
        os.close(folder)
        folder = inner
    os.close(os.open("bottom", os.O_CREAT | os.O_WRONLY, 0o644, dir_fd=folder))
    os.chown("bottom", owner, owner, dir_fd=folder)
    os.close(folder)


@needs_root
def test_the_sweep_deletes_a_users_tree_past_path_max_and_nothing_else(tmp_path):
    place = tmp_path / "place"
    place.mkdir(mode=0o1777)
    (place / "theirs").mkdir()
    os.chown(place / "theirs", NOBODY, NOBODY)
    deep_tree(str(place / "theirs"), 2000, NOBODY)
    os.symlink("/etc/passwd", place / "link")  # the user's link goes, what it names stays
    os.lchown(place / "link", NOBODY, NOBODY)
    (place / "mine.txt").write_text("root's")
    assert sweep(NOBODY, [str(place)], Budget(600)) == []  # this disk: 400 folders a second
    assert sorted(p.name for p in place.iterdir()) == ["mine.txt"]
    assert os.path.exists("/etc/passwd")


def owned_by(uid: int, top) -> list[str]:
    """Every path under `top` (any depth) that user `uid` owns."""
    found = subprocess.run(["find", str(top), "-uid", str(uid)], capture_output=True, text=True)
    return found.stdout.split()


def only_root_may_open(path: str, top) -> bool:
    """Whether a folder between `top` and `path` is root's and 0700."""
    parent = os.path.dirname(path)
    while parent != str(top) and len(parent) > len(str(top)):
        info = os.lstat(parent)
        if info.st_uid == 0 and info.st_mode & 0o777 == 0o700:
            return True
        parent = os.path.dirname(parent)
    return False


@needs_root
def test_a_sweep_out_of_time_leaves_nothing_in_reach_and_the_next_one_finishes(tmp_path):
    # A million hard links and a folder beside them, at test size: whatever the budget, the
    # links go and the folder is out of the student's reach; a later sweep deletes it.
    place = tmp_path / "place"
    place.mkdir(mode=0o1777)
    (place / "file").write_text("x")
    os.chown(place / "file", NOBODY, NOBODY)
    for k in range(300):
        os.link(place / "file", place / f"link{k}")
    for folder in ("folder", "other"):
        (place / folder).mkdir()
        (place / folder / "inside").write_text("the student's")
        for path in (place / folder, place / folder / "inside"):
            os.chown(path, NOBODY, NOBODY)
    deep_tree(str(place / "folder"), 50, NOBODY)
    (place / "mine.txt").write_text("root's")
    notes = sweep(NOBODY, [str(place)], Budget(0))
    assert len(notes) == 1 and "ran out of its 0 s" in notes[0], notes
    left = owned_by(NOBODY, place)
    assert left and all(only_root_may_open(path, place) for path in left), left
    assert [p.name for p in place.iterdir() if p.name != "mine.txt"] == [
        notes[0].split(f"{place}/")[1].split(",")[0]]
    assert sweep(NOBODY, [str(place)], Budget(600)) == []
    assert [p.name for p in place.iterdir()] == ["mine.txt"]


@needs_root
def test_survivors_of_a_sweep_are_noted(tmp_path):
    place = tmp_path / "place"
    place.mkdir(mode=0o1777)
    (place / "left").write_text("x")
    os.chown(place / "left", NOBODY, NOBODY)
    assert survivors(NOBODY, [str(place)]) == [f"entries of the student's left in {place}: 1"]


@needs_root
def test_remove_tree_out_of_time_leaves_the_rest_out_of_reach_in_its_parent(tmp_path):
    work = tmp_path / "work"
    (work / "home").mkdir(parents=True)
    os.chown(work / "home", NOBODY, NOBODY)
    deep_tree(str(work / "home"), 30, NOBODY)
    notes = remove_tree(work, Budget(0))
    assert not work.exists() and len(notes) == 1, notes
    (leftover,) = tmp_path.iterdir()
    assert leftover.name.startswith(".flappy-leftovers-") and str(leftover) in notes[0]
    assert oct(leftover.stat().st_mode & 0o777) == "0o700" and leftover.stat().st_uid == 0
    assert sweep(NOBODY, [], Budget(600), also=[str(tmp_path)]) == []
    assert list(tmp_path.iterdir()) == []


def test_the_key_calls_and_network_sockets_are_refused_in_the_student_process():
    if not sys.platform.startswith("linux") or os.uname().machine not in KEY_SYSCALLS:
        pytest.skip("a seccomp filter for Linux on x86_64 and aarch64")
    code = ("import ctypes, os, socket, subprocess\n"
            "from staff.grading.kernel_objects import KEY_SYSCALLS, refuse_lasting_calls\n"
            "print(refuse_lasting_calls())\n"
            "libc = ctypes.CDLL(None, use_errno=True)\n"
            "add_key = KEY_SYSCALLS[os.uname().machine][0][1][0]\n"
            "print(libc.syscall(add_key, b'user', b'k', b'v', ctypes.c_size_t(1),\n"
            "                   ctypes.c_long(-4)), os.strerror(ctypes.get_errno()))\n"
            "print(subprocess.run(['true']).returncode)\n"
            "for family in (socket.AF_INET, socket.AF_INET6):\n"
            "    try:\n"
            "        socket.socket(family, socket.SOCK_STREAM)\n"
            "    except OSError as err:\n"
            "        print(err.strerror)\n"
            "socket.socketpair(socket.AF_UNIX)\n"
            "print('unix sockets work')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT).stdout.split("\n")
    assert out[:6] == ["True", "-1 Operation not permitted", "0", "Operation not permitted",
                       "Operation not permitted", "unix sockets work"], (
        f"{out}: see call_filter in staff/grading/kernel_objects.py")


@needs_root
def test_the_clean_up_removes_a_users_kernel_keys(tmp_path):
    if not os.path.exists("/proc/key-users") or os.uname().machine not in KEY_SYSCALLS:
        pytest.skip("no kernel keys here")
    made = os.fork()
    if made == 0:  # as the user, without the filter: a user and a persistent keyring's key
        try:
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            libc = ctypes.CDLL(None, use_errno=True)
            add_key, _, keyctl = KEY_SYSCALLS[os.uname().machine][0][1]
            persistent = libc.syscall(keyctl, ctypes.c_long(22), ctypes.c_long(NOBODY),
                                      ctypes.c_long(-2))
            for ring in (-4, persistent):
                libc.syscall(add_key, b"user", b"flappy-test", b"v", ctypes.c_size_t(1),
                             ctypes.c_long(ring))
        finally:
            os._exit(0)
    os.waitpid(made, 0)
    assert keys_of(NOBODY) >= 3, "the keys were never made"
    assert remove_keys(NOBODY, NOBODY) == [] and keys_of(NOBODY) == 0


@needs_root
def test_writable_places_are_found_by_their_modes_not_by_a_list():
    top = Path(tempfile.mkdtemp(dir="/tmp"))  # not pytest's: others cannot enter that one
    top.chmod(0o755)
    shared = top / "a" / "b" / "shared"
    shared.mkdir(parents=True)
    shared.chmod(0o1777)
    theirs = top / "theirs"  # its owner's, however read-only: it may chmod it back
    theirs.mkdir(mode=0o500)
    os.chown(theirs, NOBODY, NOBODY)
    closed = top / "closed"  # root's alone: what lies in it is out of the user's reach
    (closed / "shared").mkdir(parents=True)
    (closed / "shared").chmod(0o1777)
    closed.chmod(0o700)
    writable_places.cache_clear()
    try:
        places = writable_places(NOBODY, NOBODY)
    finally:
        writable_places.cache_clear()
        shutil.rmtree(top)
    assert str(shared) in places and str(theirs) in places and "/tmp" in places, (
        "see writable_places in staff/grading/places.py")
    assert str(top / "a") not in places and str(closed / "shared") not in places


def test_outermost_places_and_what_they_cover():
    assert outermost(["/tmp/.X11-unix", "/tmp", "/var/tmp"]) == ["/tmp", "/var/tmp"]
    assert covers(["/tmp"], "/tmp/x/python") and not covers(["/tmp"], "/tmpx/python")


@needs_root
def test_the_graders_own_folders_lie_outside_every_place_the_student_may_write():
    folder = work_folder("flappy-test-", work_base())
    try:
        assert not covers(writable_places(NOBODY, NOBODY), folder)
        assert oct(folder.stat().st_mode & 0o777) == "0o700"
    finally:
        folder.rmdir()


def test_a_local_grader_folder_is_an_ordinary_temporary_one():
    folder = work_folder("flappy-test-")
    try:
        assert folder.is_dir() and folder.name.startswith("flappy-test-")
    finally:
        folder.rmdir()


def test_remove_tree_deletes_a_folder_deeper_than_path_max(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    deep_tree(str(home), 2000, os.geteuid())
    (home / "0").write_text("a name the staging folder's own entries could take")
    assert remove_tree(home) == [] and list(tmp_path.iterdir()) == []


@needs_root
def test_the_sweep_deletes_from_a_full_file_system_whatever_its_budget(tmp_path):
    # No free inode: the sweep must need none (it stages in one of the user's own folders),
    # and it deletes all, out of time or not: the grader's next files need the room.
    image, place = tmp_path / "fs.img", tmp_path / "place"
    subprocess.run(["mkfs.ext4", "-q", "-N", "64", str(image), "4M"], check=True)
    place.mkdir()
    subprocess.run(["mount", "-o", "loop", str(image), str(place)], check=True)
    try:
        place.chmod(0o1777)
        for k in range(200):
            try:
                (place / f"d{k}").mkdir()
            except OSError:  # no inode left
                break
            os.chown(place / f"d{k}", NOBODY, NOBODY)
        assert sweep(NOBODY, [str(place)], Budget(0)) == []
        assert sorted(p.name for p in place.iterdir()) == ["lost+found"]
    finally:
        subprocess.run(["umount", str(place)], check=True)


@pytest.mark.skipif(os.geteuid() != 0, reason="gives a folder to another user")
def test_a_grading_refuses_the_user_who_ran_sudo_and_the_owner_of_the_tree(monkeypatch,
                                                                           tmp_path):
    """Its clean-up deletes all its user owns: a TA's own account is never a grading user."""
    from staff.grading.grading import not_dedicated

    daemon = pwd.getpwnam("daemon").pw_uid
    monkeypatch.delenv("SUDO_UID", raising=False)
    assert not not_dedicated("daemon", tmp_path), "a system user of its own grades"
    monkeypatch.setenv("SUDO_UID", str(daemon))
    assert not_dedicated("daemon", tmp_path), "see not_dedicated in staff/grading/grading.py"
    monkeypatch.delenv("SUDO_UID")
    os.chown(tmp_path, daemon, -1)
    assert not_dedicated("daemon", tmp_path), "the owner of the tree being graded is a person"

"""What a student user leaves behind, found and deleted (tools/cleanup.py). The sweep's
tests need root, to own files as another user."""

import os
import subprocess
import sys

import pytest

from tools.cleanup import covers, outermost, remove_tree, sweep, work_folder, writable_places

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
    assert sweep(NOBODY, [str(place)]) == []
    assert sorted(p.name for p in place.iterdir()) == ["mine.txt"]
    assert os.path.exists("/etc/passwd")


@needs_root
def test_the_sweep_says_when_it_stops_at_its_limit(tmp_path):
    place = tmp_path / "place"
    place.mkdir(mode=0o1777)
    for name in range(30):
        (place / str(name)).write_text("x")
        os.chown(place / str(name), NOBODY, NOBODY)
    notes = sweep(NOBODY, [str(place)], limit=10)
    assert notes and "stopped after 10 entries" in notes[0]


@needs_root
def test_writable_places_are_found_by_their_modes_not_by_a_list(tmp_path):
    shared = tmp_path / "a" / "b" / "shared"
    shared.mkdir(parents=True)
    shared.chmod(0o1777)
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    os.chown(theirs, NOBODY, NOBODY)
    writable_places.cache_clear()
    try:
        places = writable_places(NOBODY, NOBODY)
    finally:
        writable_places.cache_clear()
    assert str(shared) in places and str(theirs) in places and "/tmp" in places
    assert str(tmp_path / "a") not in places


def test_outermost_places_and_what_they_cover():
    assert outermost(["/tmp/.X11-unix", "/tmp", "/var/tmp"]) == ["/tmp", "/var/tmp"]
    assert covers(["/tmp"], "/tmp/x/python") and not covers(["/tmp"], "/tmpx/python")


@needs_root
def test_the_graders_own_folders_lie_outside_every_place_the_student_may_write():
    folder = work_folder("flappy-test-", for_student_user=True)
    try:
        assert not covers(writable_places(NOBODY, NOBODY), folder)
        assert oct(folder.stat().st_mode & 0o777) == "0o700"
    finally:
        folder.rmdir()


def test_a_local_grader_folder_is_an_ordinary_temporary_one():
    folder = work_folder("flappy-test-", for_student_user=False)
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
def test_the_sweep_deletes_from_a_full_file_system(tmp_path):
    # No free inode: the sweep must need none (it stages in one of the user's own folders).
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
        assert sweep(NOBODY, [str(place)]) == []
        assert sorted(p.name for p in place.iterdir()) == ["lost+found"]
    finally:
        subprocess.run(["umount", str(place)], check=True)

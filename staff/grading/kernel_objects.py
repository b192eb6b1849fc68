"""What a student user leaves in the kernel, where no file sweep finds it: SysV IPC objects,
kernel keys and closed network connections (the keys' calls and the network sockets refused
up front by a seccomp filter). Its POSIX message
queues are files of an mqueue file system, which the sweep deletes (staff/grading/cleanup.py).
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
import time
from pathlib import Path

from staff.grading.places import c_library
from staff.grading.users import as_user

IPC_RMID = 0
IPC_TABLES = {"shm": "shmctl", "sem": "semctl", "msg": "msgctl"}  # /proc/sysvipc/<name>


def remove_ipc(uid: int) -> list[str]:
    """Remove the SysV shared memory, semaphores and message queues user `uid` made or owns.
    (POSIX message queues are files of an mqueue file system: `sweep` deletes those.)"""
    libc, notes = c_library(), []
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


# ---- kernel keys ---------------------------------------------------------------------------
# A key the student adds to its user keyring, its user session keyring or its persistent
# keyring outlives its processes (a persistent keyring by up to 3 days). The student
# process cannot make any (`refuse_lasting_calls`), and what it made anyway goes after every
# problem (`remove_keys`).
KEY_SYSCALLS = {  # machine: [(audit architecture, (add_key, request_key, keyctl)), ...]
    "x86_64": [(0xC000003E, (248, 249, 250)),   # and x32 code: these with X32_BIT set
               (0x40000003, (286, 287, 288))],  # 32-bit code on a 64-bit kernel
    "aarch64": [(0xC00000B7, (217, 218, 219))],
}
# The calls that make a network socket, per audit architecture: socket(), refused for the
# internet's families (AF_INET, AF_INET6) and allowed for the rest (AF_UNIX: the fork
# server's socket); 32-bit x86's socketcall() hides its arguments and is refused whole.
# A closed TCP connection stays in the kernel for 60 s (TIME_WAIT), its addresses shown to
# every process in /proc/net/tcp: a channel to the next grading where the student process
# has no network namespace of its own (staff/grading/places.py), which none can then open.
SOCKET_SYSCALLS = {0xC000003E: (41, None), 0x40000003: (359, 102), 0xC00000B7: (198, None)}
AF_INET, AF_INET6 = 2, 10
X32_BIT = 0x40000000
SECCOMP_RET_ALLOW, SECCOMP_RET_EPERM = 0x7FFF0000, 0x00050000 | 1  # ERRNO | EPERM
PR_SET_NO_NEW_PRIVS, PR_SET_SECCOMP, SECCOMP_MODE_FILTER = 38, 22, 2
KEYCTL_GET_KEYRING_ID, KEYCTL_CLEAR, KEYCTL_INVALIDATE, KEYCTL_GET_PERSISTENT = 0, 7, 21, 22
KEY_SPEC_PROCESS_KEYRING, KEY_SPEC_USER_KEYRING, KEY_SPEC_USER_SESSION_KEYRING = -2, -4, -5


def call_filter(machine: str) -> list[tuple[int, int, int, int]]:
    """The seccomp program that refuses the key calls and the network sockets on
    `machine`, as classic BPF instructions (code, jump if true, jump if false, k). For each
    architecture the kernel may be called with: load it; if it matches, load the call's
    number, refuse the key calls (and socketcall), and for socket() load its family and
    refuse AF_INET and AF_INET6; allow everything else."""
    ld_abs, jeq, ret, and_k = 0x20, 0x15, 0x06, 0x54
    source = []  # (code, k, label to jump to if true, if false), or a label
    for n, (arch, numbers) in enumerate(KEY_SYSCALLS[machine]):
        socket_nr, socketcall_nr = SOCKET_SYSCALLS[arch]
        refused = (*numbers, *([socketcall_nr] if socketcall_nr is not None else []))
        source += [(ld_abs, 4, None, None), (jeq, arch, None, f"next{n}"),  # seccomp_data.arch
                   (ld_abs, 0, None, None)]                                 # seccomp_data.nr
        if arch == 0xC000003E:
            source.append((and_k, 0xFFFFFFFF & ~X32_BIT, None, None))
        source += [(jeq, nr, "refuse", None) for nr in refused]
        source += [(jeq, socket_nr, None, f"allow{n}"),
                   (ld_abs, 16, None, None),                    # seccomp_data.args[0], low half
                   (jeq, AF_INET, "refuse", None), (jeq, AF_INET6, "refuse", None),
                   f"allow{n}", (ret, SECCOMP_RET_ALLOW, None, None), f"next{n}"]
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


def refuse_lasting_calls() -> bool:
    """In a child before it runs the student process: make add_key, request_key and keyctl
    (kernel keys outlive their maker), and socket() for AF_INET and AF_INET6 (closed
    connections outlive it, in /proc/net/tcp: SOCKET_SYSCALLS), fail with EPERM in it and
    in everything it starts (a seccomp filter, as in Docker's default profile), and let
    nothing it runs gain privileges (no_new_privs: no setuid program). Whether the filter
    is in place (not on other systems and machines)."""
    if not sys.platform.startswith("linux") or platform.machine() not in KEY_SYSCALLS:
        return False

    class Instruction(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte),
                    ("k", ctypes.c_uint32)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Instruction))]

    instructions = call_filter(platform.machine())
    table = (Instruction * len(instructions))(*[Instruction(*i) for i in instructions])
    program = Program(len(instructions), table)
    libc, ulong = c_library(), ctypes.c_ulong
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
    libc = c_library()  # here: a dlopen in the forked child could wait on a lock forever

    def empty_keyrings() -> None:
        # Found without being made: a keyring that does not exist stays so.
        rings = [_keyctl(libc, KEYCTL_GET_KEYRING_ID, spec, 0)
                 for spec in (KEY_SPEC_USER_KEYRING, KEY_SPEC_USER_SESSION_KEYRING)]
        with open("/proc/keys") as keys:
            if f"_persistent.{uid}:" in keys.read():
                rings.append(_keyctl(libc, KEYCTL_GET_PERSISTENT, uid, KEY_SPEC_PROCESS_KEYRING))
        for ring in (r for r in rings if r > 0):
            _keyctl(libc, KEYCTL_CLEAR, ring)
            _keyctl(libc, KEYCTL_INVALIDATE, ring)

    as_user(uid, gid, empty_keyrings)  # what it could not remove, keys_of counts below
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

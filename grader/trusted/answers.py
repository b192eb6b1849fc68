"""What comes back from the student process: an answer's arrays, read within their caps
(grader/protocol.py's ANSWER_*), and the words for when nothing usable came back.
"""

from __future__ import annotations

import io
import math
import os
import select
import time
import zipfile

import numpy as np

from grader import protocol

RESULT_LIMIT_BYTES = protocol.ANSWER_BYTES  # the largest answer read back


class StudentError(Exception):
    """The student process gave no usable answer; the message says why, in words.

    Attributes:
        reason: why, without the task's name.
        raised_in: where the student code raised, as the student process says (words for a
            message, never a grade): the student function ("rollout_episode"), "" for no
            student function, None when it did not raise but gave no answer (stopped, killed).
    """

    def __init__(self, reason: str, task: str | None = None, raised_in: str | None = None):
        self.reason = reason
        self.raised_in = raised_in
        super().__init__(f"{task}: {reason}" if task else reason)


class StudentStartError(StudentError):
    """The student process itself could not start or has gone away: no student file is
    to blame (a missing torch, a wrong FLAPPY_STUDENT_PYTHON)."""


class AnswerTooLarge(ValueError):
    """An answer holds more than protocol.ANSWER_* allow; the message says what, in words."""


def _within_its_end_record(data: bytes) -> bytes:
    """The bytes of a zip up to its end record, once the record says its directory is small.

    The zip's own end record, found as zipfile finds it, says how large its directory is:
    checked before zipfile reads the directory. np.savez writes no comment and no zip64 end
    record; the bytes are cut after the record, so that zipfile reads this one.

    Raises:
        AnswerTooLarge: a directory of more than protocol.ANSWER_ARRAYS arrays.
        ValueError: no end record, or a zip64 one.
    """
    end = data.rfind(b"PK\x05\x06", max(0, len(data) - 22 - 0xFFFF))
    if end < 0 or len(data) < end + 22 or data[end + 20:end + 22] != b"\0\0":
        raise ValueError("no zip end record")
    if data[max(0, end - 20):end - 16] == b"PK\x06\x07":
        raise ValueError("a zip64 end record")
    count = int.from_bytes(data[end + 10:end + 12], "little")
    directory = int.from_bytes(data[end + 12:end + 16], "little")
    if count > protocol.ANSWER_ARRAYS or directory > protocol.ANSWER_ARRAYS * 1024:
        raise AnswerTooLarge(f"more than {protocol.ANSWER_ARRAYS} arrays")
    return data[:end + 22]


def unpacked(data: bytes) -> dict:
    """An answer's arrays, {name: np.ndarray}, from the bytes of an .npz.

    Its size, its number of arrays, entries and strings are checked against
    protocol.ANSWER_* from the zip's directory and each array's header before any array
    is read, so that no answer (ten million one-byte strings, a zip bomb, a directory of a
    million entries) costs the checking side more than a bounded amount of time and memory.

    Raises:
        AnswerTooLarge: over a limit (its message says which, in words).
        ValueError, OSError, zipfile.BadZipFile: not an .npz of plain arrays.
    """
    zipped = _within_its_end_record(data)
    arrays, entries, strings = {}, 0, 0
    with zipfile.ZipFile(io.BytesIO(zipped)) as archive:
        members = archive.infolist()
        if len(members) > protocol.ANSWER_ARRAYS:
            raise AnswerTooLarge(f"more than {protocol.ANSWER_ARRAYS} arrays")
        if sum(m.file_size for m in members) > protocol.ANSWER_BYTES:  # no zip bombs
            raise AnswerTooLarge(f"more than {protocol.ANSWER_BYTES >> 20} MiB of arrays")
        for member in members:
            if not member.filename.endswith(".npy"):
                raise ValueError(f"{member.filename!r} is not an array")
            with archive.open(member) as f:
                version = np.lib.format.read_magic(f)
                if version not in ((1, 0), (2, 0)):  # what np.savez writes for plain arrays
                    raise ValueError(f"{member.filename!r} is not a plain array")
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0) else
                               np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(f)
            size = math.prod(shape)
            entries += size
            strings += size if dtype.kind in "US" else 0
            if entries > protocol.ANSWER_ENTRIES:
                raise AnswerTooLarge(f"more than {protocol.ANSWER_ENTRIES:,} entries in its arrays")
            if strings > protocol.ANSWER_STRINGS:
                raise AnswerTooLarge(f"more than {protocol.ANSWER_STRINGS:,} strings")
            if dtype.hasobject or size * dtype.itemsize > member.file_size:
                raise ValueError(f"{member.filename!r} is not a plain array")
        with np.load(io.BytesIO(zipped), allow_pickle=False) as npz:
            for name in npz.files:
                arrays[name] = npz[name]
    return arrays


def shaped(answer: dict, **shapes) -> dict:
    """Check that the answer has these arrays, of these shapes, holding numbers.

    A shape is a tuple whose None entries match any length, e.g. states=(None, 4). The
    tests call this before they compare anything, so that an empty or misshapen array (which
    numpy and pytest.approx compare as "equal" to anything) is never mistaken for a match.

    Raises:
        StudentError: an array is missing, of another shape, or not numeric.
    """
    for name, shape in shapes.items():
        value = answer.get(name)
        if value is None or value.dtype.kind not in "biuf":
            raise StudentError(f"the student process gave no numeric {name!r} in its answer")
        if value.ndim != len(shape) or any(s is not None and s != v
                                           for s, v in zip(shape, value.shape)):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + (
                ",)" if len(shape) == 1 else ")")
            raise StudentError(f"the student process answered {name!r} with shape "
                               f"{value.shape}, not {want}")
    return answer


def read_available(pipe, limit: int = 1 << 16) -> str:
    """What a dead process left in its pipe, at most `limit` bytes, without waiting for
    writers that may still hold it open."""
    if pipe is None:
        return ""
    chunks, size = [], 0
    while size < limit and select.select([pipe], [], [], 0.5)[0]:
        chunk = os.read(pipe.fileno(), limit - size)
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    return b"".join(chunks).decode("utf-8", "replace")


def read_until_closed(fd: int, timeout: float) -> tuple[bytes, bool]:
    """Everything written to the pipe `fd` until it closes, then close it; (data, timed out).
    An answer past RESULT_LIMIT_BYTES comes back empty."""
    chunks, size = [], 0
    deadline = time.monotonic() + timeout
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([fd], [], [], left)[0]:
                return b"", True
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return b"".join(chunks), False
            size += len(chunk)
            if size > RESULT_LIMIT_BYTES:
                return b"", False
            chunks.append(chunk)
    finally:
        os.close(fd)

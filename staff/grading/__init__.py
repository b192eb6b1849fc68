"""Root grading: what `python -m grader --student-user USER` needs beyond the student's
copy of the grader, to run the student code as an unprivileged user of its own on a machine
that grades many students (Gradescope, or staff grading submissions one after another).

- users.py: the user's processes, found in /proc and killed by root, by process id;
- places.py: where the user may write or owns anything, and the private namespaces
  (mounts, IPC, network, PIDs) its code runs in;
- cleanup.py: everything the user left, deleted after every problem;
- kernel_objects.py: its SysV IPC objects and kernel keys.

It is staff-only: the handout leaves it out (grader.trusted.assignment.handout_files), the
Gradescope bundle carries it. The trusted side reaches it through one lazy import,
grader.trusted.launch.root_grading, so that the student's grader runs without it.
staff/SECURITY.md says what it defends against, and what it cannot.
"""

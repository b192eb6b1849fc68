"""The grader's side that decides: it never imports a student file (grader/__init__.py).

    assignment       the problems, their files, points and time limits, what ships
    grade            `python -m grader`: each problem's tests in a pytest process of its own
    grades           each test's grade from its outcome records; results.json; the table
    submission       a submission's files found; the student tree each problem runs in
    handout          the handout: the reference with every solution region blanked
    sandbox          the student process (a fork server, or one interpreter per task)
    session          this test session's student process, and the calls the tests make
    answers          what comes back from it: arrays within their caps, or StudentError
    users            the student user's processes, found and killed at once
    cleanup          what a student user leaves in files: put out of reach, deleted
    places           where it may write, and the private namespaces over those places
    kernel_objects   what it leaves in the kernel: SysV IPC objects and keys
    pytest_outcomes  the pytest plugin whose log decides the grade
    score            the pytest plugin that prints the score at the end of a run
    quoting          the one helper that cuts and quotes text
    checks           what the autograder files' checks say when they fail
"""

"""The grader's side that decides: it never imports a student file (grader/__init__.py).

    assignment       the problems, their files and points, what ships to students
    grade            `python -m grader`: each problem's tests in a pytest process, the grades
    sandbox          starts the student process and calls it; the answers' caps
    cleanup          what a student user leaves: processes, files, IPC objects, keys
    pytest_outcomes  the pytest plugin whose log decides the grade
    quoting          the one helper that cuts and quotes student text
    checks           what the autograder files' checks say when they fail
    handout          the handout: the reference with every solution region blanked
"""

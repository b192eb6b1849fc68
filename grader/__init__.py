"""The autograder, in two sides that a folder keeps apart: one decides, the other runs the
student's code.

    python -m grader                  # grade this tree, as the autograder does (grader/trusted/grade.py)

grader/trusted/    the side that decides: grades, starts and cleans up after the student
                   process, checks its answers, logs each test's outcome. It never imports a
                   student file (bc.py, flow.py, dagger.py) nor the sandboxed side.
grader/sandboxed/  the side that runs in the student's process: the fork server, the tasks
                   (one student function each), the spies and the stand-in GPU.
grader/protocol.py what both sides agree on: the student process's limits, its READY, the
                   limits on text and answers (standard library only, so both may import it).
"""

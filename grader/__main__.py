"""`python -m grader`: grade the problems with their autograder files (grader/trusted/grade.py)."""

import sys

from grader.trusted.grade import main

sys.exit(main())

"""Provided code: the machinery around the three problems. Nothing here is a blank.

Read it if you like; you edit only bc.py, flow.py and dagger.py (and their tests tell you
what is wrong). A folder is a layer, and imports only point down (a staff test checks it):

provided/ itself is the base the student files build on (no student file imported here):
    chunks       the chunk length, EXECUTE_STEPS and windowing (numpy only)
    policy       the ChunkPolicy interface every policy offers
    training     the minibatch loop shared by BC and flow matching, and DAgger's Snapshot
    evaluation   the vectorised, receding-horizon evaluator, and a results row
    seeds        seed_everything and the disjoint env seed ranges
    settings     every default of the methods and ablations (no torch: --help is fast)
    bands        what each method reaches with its defaults: the expected bands (no torch)
    files        atomic writes that Ctrl-C cannot tear
    patching     one way to put stand-ins where student code looks names up
    tracebacks   which student function an error was raised in

What runs the student files (methods, ablations, results, figures) is the top-level
experiments/ package, above them; the autograder is a package of its own, grader/.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent  # the project root: main.py, bc.py, flow.py, dagger.py
STUDENT_MODULES = ("bc", "flow", "dagger")  # the files with blanks, bc.py, flow.py, dagger.py

"""The house in its layers (staff/DESIGN.md): no import runs from a lower layer to a
higher one, env/ and expert.py need no torch, every provided module has a test file, and
no function but the student files' takes more than MAX_PARAMETERS parameters."""

import ast
import sys
from pathlib import Path

from provided import ROOT

# From the bottom up; a module may import its own layer and the ones below.
LAYERS = (
    ("grader.protocol",),                       # what both sides of the grader agree on: stdlib
    ("env",),                                   # the physics: numpy and gymnasium
    ("provided",),                              # the base the student files build on
    ("expert",),                                # the experts: numpy, the base's chunks
    ("bc", "flow", "dagger"),                   # the student files
    ("experiments", "grader.sandboxed"),        # what runs them, and the grader's student side
    ("grader.trusted", "grader"),               # the grader's side that decides (never runs them)
    ("staff.grading",),                           # root grading: staff-only, never in the handout
    ("main", "tests", "staff"),                 # the command line, the autograder, the staff's
)
STUDENT_FILES = ("bc", "flow", "dagger")


def layer(module: str) -> int | None:
    """The layer of a project module ("experiments.results_plots"), None for anything else:
    that of the longest name in LAYERS it is or lies in ("grader.protocol" is not "grader")."""
    found = [(len(top), index) for index, tops in enumerate(LAYERS) for top in tops
             if module == top or module.startswith(top + ".")]
    return max(found)[1] if found else None


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path) -> set[str]:
    """Every project module `path` imports, at the top or inside a function."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:  # "from provided import chunks" imports provided.chunks
                sub = f"{node.module}.{alias.name}"
                is_module = (ROOT / Path(*sub.split("."))).with_suffix(".py").exists()
                names.add(sub if is_module else node.module)
    return names


def project_files() -> list[Path]:
    """The Python files of every layer's modules and folders (never a venv in the checkout)."""
    tops = {name.split(".")[0] for names in LAYERS for name in names}
    return sorted(path for top in tops
                  for path in [*ROOT.glob(f"{top}.py"), *ROOT.glob(f"{top}/**/*.py")])


def test_no_import_runs_from_a_lower_layer_to_a_higher_one():
    upward = []
    for path in project_files():
        own = layer(module_name(path))
        for name in imported(path):
            theirs = layer(name)
            if own is not None and theirs is not None and theirs > own:
                upward.append(f"{module_name(path)} (layer {own}) imports {name} (layer {theirs})")
    assert not upward, "\n".join(upward)


# What the deciding side may import of the sandboxed side: the spies, for the autograder's
# checks to play a spy again and know what it must have done (grader/trusted/dagger_checks.py).
SPIES = "grader.sandboxed.spies"


def within(name: str, tops) -> bool:
    return any(name == top or name.startswith(top + ".") for top in tops)


def reached(module: str) -> set[str]:
    """The project modules `module` imports, however indirectly, itself among them."""
    seen, todo = set(), [module]
    while todo:
        name = todo.pop()
        path = (ROOT / Path(*name.split("."))).with_suffix(".py")
        if not path.exists():  # a package: its __init__.py
            path = ROOT / Path(*name.split(".")) / "__init__.py"
        if name in seen or not path.exists():
            continue
        seen.add(name)
        todo += [n for n in imported(path) if layer(n) is not None]
    return seen


def test_the_graders_deciding_side_never_imports_student_code_nor_the_sandboxed_side():
    """Below it lie only the provided base, the env and the experts, which import no student
    file either (the layers), and of the sandboxed side it imports the spies alone, which
    import no student file however indirectly: so nothing it imports is student code."""
    forbidden = (*STUDENT_FILES, "grader.sandboxed", "experiments")
    found = [f"{module_name(path)} imports {name}" for path in ROOT.glob("grader/trusted/*.py")
             for name in imported(path) if name != SPIES and within(name, forbidden)]
    found += [f"{SPIES} imports {name}" for name in reached(SPIES)
              if within(name, (*STUDENT_FILES, "experiments", "grader.sandboxed.tasks",
                               "grader.sandboxed.server"))]
    assert not found, "\n".join(found)


# The one way from the grader into root grading, the staff's package: a lazy import by
# name, so that the students' grader, which does not have it, runs without it.
ROOT_SEAM = ("grader/trusted/launch.py", "staff.grading")


def test_the_grader_reaches_root_grading_only_through_its_seam():
    """No import of staff.grading in the grader; the package's name in one file of it."""
    seam_file, package = ROOT_SEAM
    found = [f"{module_name(path)} imports {name}" for path in [*ROOT.glob("grader/*.py"),
                                                                 *ROOT.glob("grader/*/*.py")]
             for name in imported(path) if within(name, ("staff",))]
    named = [path.relative_to(ROOT).as_posix() for path in ROOT.glob("grader/*/*.py")
             if f'"{package}' in path.read_text(encoding="utf-8")]
    assert not found and named == [seam_file], (found, named)


def test_the_graders_protocol_is_standard_library_only():
    names = {n.split(".")[0] for n in imported(ROOT / "grader" / "protocol.py")}
    assert not names - set(sys.stdlib_module_names), names


def test_the_env_and_the_experts_need_no_torch():
    for path in [*ROOT.glob("env/*.py"), ROOT / "expert.py"]:
        assert not {n for n in imported(path) if n.split(".")[0] == "torch"}, path


# Where the tests of a folder's modules live: tests/ mirrors the code by what it tests.
TEST_FOLDERS = {"provided": "staff/tests/provided", "experiments": "staff/tests/experiments",
                "grader/sandboxed": "staff/tests/grader", "grader": "staff/tests/grader"}


# A module tested in another's test file: the bands' record, with the bands.
TESTED_WITH = {"measured_bands": "bands"}


def test_every_provided_module_has_a_test_file():
    missing = []
    for folder, tests in TEST_FOLDERS.items():
        for path in (ROOT / folder).glob("*.py"):
            stem = TESTED_WITH.get(path.stem, path.stem)
            if path.name not in ("__init__.py", "__main__.py") and not (
                    ROOT / tests / f"test_{stem}.py").exists():
                missing.append(f"{path.relative_to(ROOT).as_posix()} (no {tests}/test_{path.stem}.py)")
    assert not missing, f"modules without a test file: {missing}"


MAX_PARAMETERS = 9  # of a function, self and cls not counted, *args and **kwargs one each


def test_no_function_but_the_student_files_takes_more_than_nine_parameters():
    """A longer list is a spec to group (provided.settings.Run, training.Schedule, a task's
    spies); the student files' signatures are the study guide's."""
    found = []
    for path in project_files():
        if module_name(path) in STUDENT_FILES:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                args = node.args
                named = [a.arg for a in (*args.posonlyargs, *args.args)]
                count = (len(named) - (named[:1] in (["self"], ["cls"])) + len(args.kwonlyargs)
                         + (args.vararg is not None) + (args.kwarg is not None))
                if count > MAX_PARAMETERS:
                    found.append(f"{path.relative_to(ROOT).as_posix()}:{node.lineno} "
                                 f"{getattr(node, 'name', 'lambda')} takes {count}")
    assert not found, f"more than {MAX_PARAMETERS} parameters: {found}"


def test_tests_holds_the_autograder_alone_and_the_staffs_tests_lie_by_what_they_test():
    """tests/ ships: the autograder files and their conftest, nothing else. Every other test
    lies in staff/tests, in the folder of what it tests."""
    top = sorted(p.name for p in (ROOT / "tests").iterdir() if p.name != "__pycache__")
    assert top == ["conftest.py", "test_bc.py", "test_dagger.py", "test_flow.py"], top
    staff = ROOT / "staff" / "tests"
    folders = {p.name for p in staff.iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert folders == {"env", "provided", "experiments", "grader"}, folders


def test_the_top_level_is_the_design_cards():
    top = {p.name for p in ROOT.iterdir() if not p.name.startswith(".")} - {"results", "build"}
    top -= {p for p in top if p.endswith(".egg-info") or p == "__pycache__"}
    assert top == {"main.py", "dagger.py", "expert.py", "bc.py", "flow.py", "env", "tests",
                   "pyproject.toml", "README.md", "provided", "experiments", "grader", "staff"}, top

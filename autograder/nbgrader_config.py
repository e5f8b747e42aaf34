# nbgrader configuration of a course_il course directory.
#
# `course-il assign --course-dir DIR` copies this file to DIR/nbgrader_config.py (once: an edited copy
# is kept) next to source/, release/, submitted/, autograded/, feedback/ and gradebook.db. Every path
# below is taken relative to the folder this file is in, so the course directory can be moved, and
# `nbgrader COMMAND --course-dir DIR` works from any folder. This is an nbgrader config file, not a
# module to import: nbgrader runs it with `get_config` defined. docs/instructors.md explains each part.
import os

c = get_config()  # noqa: F821 (nbgrader defines it)
here = os.path.dirname(os.path.abspath(__file__))

# --- the course ------------------------------------------------------------------------------------
c.CourseDirectory.course_id = "course_il"
c.CourseDirectory.root = here
c.CourseDirectory.db_url = "sqlite:///" + os.path.join(here, "gradebook.db")
# one assignment per notebook, named after it: source/01_behavior_cloning/01_behavior_cloning.ipynb
c.CourseDirectory.source_directory = "source"          # solutions/ copied here by course-il assign
c.CourseDirectory.release_directory = "release"        # what students get (== the repository's notebooks/)
c.CourseDirectory.submitted_directory = "submitted"    # submitted/<student>/<assignment>/<notebook>.ipynb
c.CourseDirectory.autograded_directory = "autograded"  # executed copies, with the checks' messages
c.CourseDirectory.feedback_directory = "feedback"      # feedback/<student>/<assignment>/<notebook>.html

# --- the release: how solutions and hidden tests are removed --------------------------------------
# The kit's notebooks mark answers with nbgrader's default delimiters (`### BEGIN SOLUTION` /
# `### END SOLUTION`, `### BEGIN HIDDEN TESTS` / `### END HIDDEN TESTS`) in cells that carry nbgrader
# metadata; a delimiter outside such a cell is an error, not a silent leak.
c.ClearSolutions.begin_solution_delimeter = "BEGIN SOLUTION"
c.ClearSolutions.end_solution_delimeter = "END SOLUTION"
c.ClearSolutions.enforce_metadata = True
c.ClearHiddenTests.begin_test_delimeter = "BEGIN HIDDEN TESTS"
c.ClearHiddenTests.end_test_delimeter = "END HIDDEN TESTS"
c.ClearHiddenTests.enforce_metadata = True
# course-il assign then replaces this stub by one that names the exercise
c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\nraise NotImplementedError()"}
# a written answer looks like one: marked, and it says how to edit it
c.ClearSolutions.text_stub = ("> \u270f\ufe0f **Your answer** (written, graded by hand): double-click this cell, "
                              "replace the line below with your answer, then Shift+Enter.\n\nYOUR ANSWER HERE")

# --- autograde: executing a submission -------------------------------------------------------------
# nbgrader sets NBGRADER_EXECUTION, and the notebooks then run their fast profile: a whole notebook takes
# under a minute, its slowest cell about 20 s on a busy two-core laptop, but for the test cells of the
# integration checks, which train as `course-il grade` does (04's: 27 s on a quiet machine, 43 s at load 4.5).
# The limit is per cell; a cell that hits it is interrupted, shows the message below and scores 0, and the
# notebook's next cells still run. It is never below an exercise's own timeout in autograder/contract.py
# (`course-il grade --list`), so both front ends give a correct answer the same time (tests/grading/test_timeouts.py).
cell_timeout = 120  # seconds
c.Execute.timeout = cell_timeout
c.Execute.interrupt_on_timeout = True
c.Execute.error_on_timeout = {
    "ename": "CellTimeoutError",
    "evalue": "",
    "traceback": [f"CellTimeoutError: this cell ran longer than the grader's time limit per cell ({cell_timeout} s, "
                  "Execute.timeout in nbgrader_config.py) and was interrupted: an endless loop?"],
}
c.Execute.startup_timeout = 120        # seconds for a kernel to start (torch imports slowly on a loaded machine)
c.Execute.iopub_timeout = 30           # seconds to wait for a cell's last output after it finished
c.Execute.raise_on_iopub_timeout = True
c.Execute.execute_retries = 0          # a kernel that dies (out of memory) is that submission's failure
# Kernels inherit nbgrader's environment: one torch thread each (several OpenMP threads busy-waiting on a
# shared machine make every cell slower), no figure windows.
for name, value in (("OMP_NUM_THREADS", "1"), ("MKL_NUM_THREADS", "1"), ("OMP_WAIT_POLICY", "PASSIVE"),
                    ("MPLBACKEND", "Agg")):
    os.environ.setdefault(name, value)

# --- stderr --------------------------------------------------------------------------------------
# nbgrader gives 0 points to a test cell with *any* output on stderr. The kit's checks already send what
# the student's code writes to sys.stderr (a progress bar, a log line) to stdout and ignore Python
# warnings while they run; what they cannot catch is text written to file descriptor 2 by C code (torch's
# "[W1215 ...]" warnings). Drop stderr outputs that are warnings, so that a warning never costs points; a
# failed check is an error output, not a stderr stream, and is not affected.
c.IgnorePattern.enabled = True
c.IgnorePattern.pattern = r"(?m)Warning|^\[W\d{4} "

# at most this many lines of output per cell in the autograded copy and the feedback (a flood of prints)
c.LimitOutput.max_lines = 1000
c.LimitOutput.max_traceback = 100

# --- JupyterHub (see docs/instructors.md): uncomment on the hub ---------------------------------------
# c.Exchange.root = "/srv/nbgrader/exchange"   # the folder nbgrader's exchange shares with the students

"""The grader's commands of ``course-il`` (``assign``, ``grade``, ``gradescope-bundle``), mounted by ``autograder.cli``."""

"""The hostile-submission corpus: code that attacks the grader rather than answering the exercise."""

"""`bidexhd reproduce` and the quickstart: the paper's protocol (teachers, ablations, students, BC, evaluation,
report) as a resumable plan."""

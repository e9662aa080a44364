"""The student's child process: its refusals and the stand-ins' messages (its work with a real
exercise is tested in test_grading_exercise.py)."""

import os
import subprocess
import sys

from mva_tutorial.course.grading_child import REFERENCE_MARK, forbidden_message


def test_a_stand_ins_message_is_marked_and_says_what_to_do():
    text = forbidden_message("mva_tutorial.ops.splat.lift")
    assert text.startswith(REFERENCE_MARK) and "use your own implementation" in text


def test_the_child_refuses_a_job_that_is_not_a_frame():
    res = subprocess.run([sys.executable, "-m", "mva_tutorial.course.grading_child"], input=b"junk",
                         capture_output=True, timeout=120,
                         env={**os.environ, "MVA_ANSWER_FD": "1"})
    assert res.returncode == 2 and b"not a frame of plain data" in res.stderr
    assert b"Traceback" not in res.stderr

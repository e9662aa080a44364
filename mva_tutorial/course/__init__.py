"""The course: the exercises' self-checks (:mod:`.checks`), student versions and grading
(:mod:`.assignments`, ``mva-tutorial assignments``; :mod:`.grading` and the isolated
child process of :mod:`.grading_sandbox`, :mod:`.grading_child`, :mod:`.grading_exercise`,
:mod:`.grading_wire`), the nbgrader markers (:mod:`.markers`) and notebook 09's capstone
(:mod:`.capstone`).
"""

from ..namespace import lazy_exports

_NAMES = {  # name -> the module of this package that defines it
    "StudentNotebook": "assignments", "TAG": "assignments", "build": "assignments",
    "make_student_notebook": "assignments",
    "JOINT_TERMS": "capstone", "joint_objective": "capstone",
    "occupancy_iou": "capstone", "occupancy_probs": "capstone", "train_whole_model": "capstone",
    "COLUMNS": "grading", "Item": "grading", "MAX_NOTEBOOK_BYTES": "grading",
    "check_out": "grading", "course_items": "grading", "escape_cell": "grading",
    "find_cell": "grading", "grade": "grading", "grade_student": "grading",
    "read_submission": "grading", "run_exercise": "grading", "totals": "grading",
    "write_rows": "grading",
    "CHILD_START_S": "grading_exercise", "ExerciseFailed": "grading_exercise",
    "Outcome": "grading_exercise", "StudentError": "grading_exercise",
    "StudentFunction": "grading_exercise", "copied_reference": "grading_exercise",
    "free_names": "grading_exercise", "grade_exercise": "grading_exercise",
    "CODE_STUB": "markers", "MARKDOWN_STUB": "markers", "MASTER_DIR": "markers",
    "nbgrader_meta": "markers", "strip_hidden_tests": "markers", "strip_regions": "markers",
    "strip_solution": "markers",
}

__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

"""The course: the exercises' self-checks (:mod:`.checks`), student versions and grading
(:mod:`.assignments`, ``mva-tutorial assignments``; :mod:`.grading` and the isolated
child process of :mod:`.grading_sandbox`, :mod:`.grading_child`, :mod:`.grading_exercise`,
:mod:`.grading_wire`), the nbgrader markers (:mod:`.markers`) and notebook 09's capstone
(:mod:`.capstone`).
"""

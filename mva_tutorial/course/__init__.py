"""The course: the exercises' self-checks (:mod:`.checks`), student versions and grading
(:mod:`.assignments`, ``mva-tutorial assignments``; :mod:`.grading` and the isolated
child process of :mod:`.grading_sandbox`, :mod:`.grading_child`, :mod:`.grading_exercise`,
:mod:`.grading_wire`), the nbgrader markers (:mod:`.markers`) and notebook 09's capstone
(:mod:`.capstone`).
"""

from ..namespace import lazy_exports

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("assignments", "capstone", "grading", "grading_exercise", "markers")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)

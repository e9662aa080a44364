"""Self-checks for the tutorial's exercises: one ``check_<exercise>(fn)`` per exercise.

The cell after each exercise in a notebook runs, e.g., ``checks.check_closure(my_closure)``.
The checker calls the student's function on fixed and random inputs, compares the results with
the package's own implementation, and either prints one line::

    check_closure: passed (4 cases: every type, batches, n=5, z axis)

or raises :class:`CheckFailed` (an ``AssertionError``) that says which input, the expected
value against the one returned, and, for the common mistakes (unnormalised weights, wrong
axis order, division by zero in empty cells, choosing a threshold on the test split, ...),
the likely cause. The checks are pure functions of the student's function: no files,
no data set, a fraction of a second each.

=================  ==========  ==========================================================
exercise           notebook    checker
=================  ==========  ==========================================================
closure            01          :func:`check_closure`: the closure of each symmetry type
cont_distance      01          :func:`check_cont_distance`: analytic distance, rot_cont_z
coord_loss         01          :func:`check_coord_loss`: L_c
spurious_loss      01          :func:`check_spurious_loss`: L_s
cell_weights       03          :func:`check_cell_weights`: the trilinear splat weights
aggregate          04          :func:`check_aggregate`: view averaging with empty cells
composite          07          :func:`check_composite`: softmax-over-depth compositing
threshold_iou      06          :func:`check_threshold_iou`: IoU at a validation threshold
project_points     02          :func:`check_project_points`: the pinhole projection
nocs_from_depth    02          :func:`check_nocs_from_depth`: NOCS by unprojecting depth
lift               03          :func:`check_lift`: eqs. 3-4, splatting the closures
occupancy_head     05          :func:`check_occupancy_head`: conv 3^3, ReLU, conv 1^3
occupancy_loss     05          :func:`check_occupancy_loss`: L_vol, stable cross-entropy
ray_points         07          :func:`check_ray_points`: samples in the camera frustum
dnp_lift           08          :func:`check_dnp_lift`: DnP's lifting from depth and pose
joint_loss         09          :func:`check_joint_loss`: L_c + L_s + L_vol + L_vs
=================  ==========  ==========================================================

Every checker takes ``hidden=True`` for other random cases (the graded copies' hidden
tests), and runs the student's function under :func:`forbid`: the package's answer to the
exercise (and library functions its text forbids, such as ``torch.softmax`` for compositing)
then raise "use your own implementation".

Layout: this package's face is the names above; its modules are :mod:`.core` (CheckFailed,
Mistake, compare and the messages), :mod:`.guard` (FORBIDDEN, forbid and ``call``, which
runs the student's function under the guard), and the checkers by topic, :mod:`.symmetry`
(01), :mod:`.geometry` (02, 07, 08), :mod:`.volume` (03, 04, 06, 07) and :mod:`.models`
(03, 05, 09).
"""

from __future__ import annotations

from .core import CheckFailed
from .geometry import check_dnp_lift, check_nocs_from_depth, check_project_points, check_ray_points
from .guard import FORBIDDEN, forbid
from .models import check_joint_loss, check_lift, check_occupancy_head, check_occupancy_loss
from .symmetry import check_closure, check_cont_distance, check_coord_loss, check_spurious_loss
from .volume import check_aggregate, check_cell_weights, check_composite, check_threshold_iou

__all__ = ["EXERCISES", "FORBIDDEN", "CheckFailed", "check_aggregate", "check_cell_weights",
           "check_closure", "check_composite", "check_cont_distance", "check_coord_loss",
           "check_dnp_lift", "check_joint_loss", "check_lift", "check_nocs_from_depth",
           "check_occupancy_head", "check_occupancy_loss", "check_project_points",
           "check_ray_points", "check_spurious_loss", "check_threshold_iou", "forbid"]

EXERCISES: dict[str, tuple[str, object]] = {
    "closure": ("01", check_closure),
    "cont_distance": ("01", check_cont_distance),
    "coord_loss": ("01", check_coord_loss),
    "spurious_loss": ("01", check_spurious_loss),
    "cell_weights": ("03", check_cell_weights),
    "aggregate": ("04", check_aggregate),
    "composite": ("07", check_composite),
    "threshold_iou": ("06", check_threshold_iou),
    "project_points": ("02", check_project_points),
    "nocs_from_depth": ("02", check_nocs_from_depth),
    "lift": ("03", check_lift),
    "occupancy_head": ("05", check_occupancy_head),
    "occupancy_loss": ("05", check_occupancy_loss),
    "ray_points": ("07", check_ray_points),
    "dnp_lift": ("08", check_dnp_lift),
    "joint_loss": ("09", check_joint_loss),
}
"""Exercise id (the nbgrader ``grade_id`` of its solution cell) -> (notebook, checker)."""

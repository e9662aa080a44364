"""Tests for mva_tutorial.ops.coverage: surface cells, coverage, ground-truth lifting and
aggregation.

The synthetic object is an axis-aligned box of whole cells, centred in the grid (so it has the
reflect_y and rot2_z symmetries), whose "views" each see one face: the NOCS of every pixel lies
on that face, and every pixel has one colour per view.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mva_tutorial.ops import coverage as cov
from mva_tutorial.ops.splat import splat_points_reference
from mva_tutorial.ops.symmetry import closure

R, H = 16, 20
LO, HI = (4, 5, 3), (11, 10, 12)  # inclusive cell ranges of the box in x, y, z (centred)
COLOURS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), (0.0, 1.0, 1.0)]
FACES = [(1, +1), (1, -1), (0, +1), (0, -1), (2, +1)]  # (axis, side) seen by views 0..4


def _centre(i):
    return -0.5 + (np.asarray(i) + 0.5) / R


def _box_item(symmetry="reflect_y"):
    occ = np.zeros((R, R, R), bool)
    occ[LO[0]:HI[0] + 1, LO[1]:HI[1] + 1, LO[2]:HI[2] + 1] = True
    nocs, rgb = np.zeros((5, 3, H, H)), np.zeros((5, 3, H, H))
    mask = np.ones((5, 1, H, H), bool)
    mask[:, :, 0] = False  # a background row: NOCS 0 there must be ignored
    for v, (axis, side) in enumerate(FACES):
        a, b = [d for d in range(3) if d != axis]
        # points span the cell centres of the face, so their spread stays inside the box's rows
        ua = np.linspace(_centre(LO[a]), _centre(HI[a]), H)
        ub = np.linspace(_centre(LO[b]), _centre(HI[b]), H)
        plane = -0.5 + ((HI[axis] + 1) if side > 0 else LO[axis]) / R  # the outer face
        p = np.zeros((3, H, H))
        p[a], p[b] = np.meshgrid(ua, ub, indexing="ij")
        p[axis] = plane
        nocs[v] = np.where(mask[v], p + 0.5, 0.0)
        rgb[v] = np.asarray(COLOURS[v])[:, None, None] * mask[v]
    return {"nocs": torch.tensor(nocs, dtype=torch.float32),
            "rgb": torch.tensor(rgb, dtype=torch.float32), "mask": torch.tensor(mask),
            "occupancy": torch.tensor(occ), "symmetry": symmetry, "object_id": "box"}


def _surface_naive(occ):
    out = np.zeros_like(occ)
    for i, j, k in zip(*np.nonzero(occ)):
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            n = (i + d[0], j + d[1], k + d[2])
            if not all(0 <= c < occ.shape[0] for c in n) or not occ[n]:
                out[i, j, k] = True
    return out


def test_surface_cells_matches_naive_neighbour_loop():
    rng = np.random.default_rng(0)
    occ = rng.random((9, 9, 9)) < 0.6
    occ[0, 4, 4] = occ[8, 8, 8] = True  # border cells count as having an empty neighbour
    np.testing.assert_array_equal(cov.surface_cells(occ), _surface_naive(occ))
    box = _box_item()["occupancy"]
    surf = cov.surface_cells(box)
    inner = [(h - lo + 1 - 2) for lo, h in zip(LO, HI)]
    assert surf.sum() == box.sum() - np.prod(inner)  # a box minus its interior


def test_one_face_coverage_is_its_share_of_the_surface_and_half_spills_out():
    item = _box_item()
    res = cov.aggregate_ground_truth(item, 1, use_symmetry=False)
    surf = _surface_naive(item["occupancy"].numpy())
    face = np.zeros_like(surf)
    face[:, HI[1], :] = item["occupancy"].numpy()[:, HI[1], :]  # the +y layer of cells
    np.testing.assert_array_equal(res["evidence"] & surf, face)
    assert res["coverage"] == pytest.approx(face.sum() / surf.sum())
    # points on the outer face put half their y-weight into the empty layer outside
    assert res["outside"] == pytest.approx(0.5, abs=1e-6)
    assert cov.evidence_outside(res["W_bar"], item["occupancy"], dilate=1) == 0.0
    # every foreground pixel contributes a total weight of 1 (all its corners are in the grid)
    assert res["W_bar"].sum() == pytest.approx(item["mask"][0].sum().item(), rel=1e-5)
    red = res["V_bar"][:, res["evidence"]]
    np.testing.assert_allclose(red, np.array(COLOURS[0])[:, None].repeat(red.shape[1], 1),
                               atol=1e-5)
    assert res["symmetry"] == "identity" and res["n_views"] == 1


@pytest.mark.parametrize("sym", ["reflect_y", "rot2_z"])
def test_symmetry_closure_fills_the_opposite_face(sym):
    item = _box_item(sym)
    plain = cov.aggregate_ground_truth(item, 1, use_symmetry=False)
    full = cov.aggregate_ground_truth(item, 1, use_symmetry=True)
    assert full["symmetry"] == sym
    assert full["coverage"] == pytest.approx(2 * plain["coverage"])  # +y face and -y face
    assert full["evidence"][:, LO[1], :].any() and not plain["evidence"][:, LO[1], :].any()
    assert cov.evidence_outside(full["W_bar"], item["occupancy"], dilate=1) == 0.0
    # the copies carry the colour of the view that saw the original
    np.testing.assert_allclose(full["V_bar"][:, full["evidence"]].T,
                               np.broadcast_to(COLOURS[0], (full["evidence"].sum(), 3)),
                               atol=1e-5)


def test_views_average_their_colours():
    item = _box_item()
    two = cov.aggregate_ground_truth(item, 2, use_symmetry=True)  # +y red, -y green, reflected
    seen = two["evidence"] & two["surface"]
    inner = seen[LO[0] + 1:HI[0], :, LO[2] + 1:HI[2]]  # away from the edges of other faces
    assert inner.any()
    mean = two["V_bar"][:, LO[0] + 1:HI[0], :, LO[2] + 1:HI[2]][:, inner]
    np.testing.assert_allclose(mean, np.array([[0.5], [0.5], [0.0]]).repeat(mean.shape[1], 1),
                               atol=1e-5)


def test_aggregate_matches_naive_reference_lift():
    item = _box_item("rot4_z")  # not the box's true symmetry: only the arithmetic is checked
    n = 3
    res = cov.aggregate_ground_truth(item, n, use_symmetry=True)
    pts, cols = [], []
    for v in range(n):
        m = item["mask"][v, 0].reshape(-1)
        p = (item["nocs"][v] - 0.5).reshape(3, -1).T[m].double()  # (P, 3)
        c = item["rgb"][v].reshape(3, -1).T[m].double()
        orbit = closure(p, "rot4_z")  # (P, 4, 3)
        pts.append(orbit.reshape(-1, 3))
        cols.append(c[:, None].expand(-1, 4, -1).reshape(-1, 3))
    pts, cols = torch.cat(pts)[None], torch.cat(cols)[None]
    v_sum, w_sum = splat_points_reference(pts, cols, torch.ones(pts.shape[:2], dtype=pts.dtype),
                                          R)
    np.testing.assert_allclose(res["W_bar"], w_sum[0, 0].numpy(), atol=1e-4)
    ref = (v_sum / w_sum.clamp_min(1e-6))[0].numpy()
    np.testing.assert_allclose(res["V_bar"], ref, atol=1e-4)
    assert res["coverage"] == pytest.approx(cov.surface_coverage(w_sum[0], item["occupancy"]))


def test_coverage_curve_agrees_with_single_aggregations_and_grows():
    items = [_box_item("reflect_y"), _box_item("rot2_z")]
    plain = cov.coverage_curve(items, use_symmetry=False)
    full = cov.coverage_curve(items, use_symmetry=True, max_views=4)
    assert plain["coverage"].shape == (2, 5) and full["coverage"].shape == (2, 4)
    np.testing.assert_array_equal(plain["views"], np.arange(1, 6))
    for i, item in enumerate(items):
        for n in (1, 3, 5):
            one = cov.aggregate_ground_truth(item, n, use_symmetry=False)
            assert plain["coverage"][i, n - 1] == pytest.approx(one["coverage"])
            assert plain["outside"][i, n - 1] == pytest.approx(one["outside"], abs=1e-6)
    assert (np.diff(plain["coverage"], axis=1) >= 0).all()
    assert (full["coverage"] >= plain["coverage"][:, :4] - 1e-12).all()
    assert (full["coverage"][:, 0] > plain["coverage"][:, 0]).all()
    assert (plain["outside_far"] == 0).all() and (full["outside_far"] == 0).all()


def test_threshold_and_empty_cases():
    occ = np.zeros((4, 4, 4), bool)
    occ[1:3, 1:3, 1:3] = True
    w = np.zeros((4, 4, 4))
    w[1, 1, 1], w[2, 2, 2] = 0.2, 0.01
    assert cov.surface_coverage(w, occ) == pytest.approx(1 / 8)
    assert cov.surface_coverage(w, occ, eps=0.001) == pytest.approx(2 / 8)
    assert cov.surface_coverage(torch.tensor(w)[None], occ) == pytest.approx(1 / 8)
    assert cov.surface_coverage(w, np.zeros_like(occ)) == 0.0
    assert cov.evidence_outside(np.zeros((4, 4, 4)), occ) == 0.0
    w[0, 0, 0] = 0.79
    assert cov.evidence_outside(w, occ) == pytest.approx(0.79 / 1.0)


def test_bad_inputs_raise_clear_errors():
    item = _box_item()
    with pytest.raises(ValueError, match="n_views"):
        cov.aggregate_ground_truth(item, 6)
    with pytest.raises(ValueError, match="n_views"):
        cov.aggregate_ground_truth(item, 0)
    with pytest.raises(TypeError, match="n_views.*must be an int, got bool"):
        cov.aggregate_ground_truth(item, True)  # True is not a count
    with pytest.raises(ValueError, match="unknown"):
        cov.aggregate_ground_truth(dict(item, symmetry="unknown"), 1, use_symmetry=True)
    assert cov.aggregate_ground_truth(dict(item, symmetry="unknown"), 1)["coverage"] > 0
    with pytest.raises(ValueError, match="lacks"):
        cov.aggregate_ground_truth({"nocs": item["nocs"]}, 1)
    with pytest.raises(TypeError, match="dict"):
        cov.aggregate_ground_truth([1, 2], 1)
    with pytest.raises(ValueError, match=r"item\['rgb'\]"):
        cov.aggregate_ground_truth(dict(item, rgb=item["rgb"].permute(0, 2, 3, 1)), 1)
    with pytest.raises(ValueError, match="cubic"):
        cov.surface_cells(np.zeros((4, 4, 5), bool))
    with pytest.raises(ValueError, match="same grid"):
        cov.surface_coverage(np.zeros((4, 4, 4)), np.zeros((5, 5, 5), bool))
    with pytest.raises(ValueError, match="NaN"):
        cov.surface_coverage(np.full((4, 4, 4), np.nan), np.zeros((4, 4, 4), bool))
    with pytest.raises(ValueError, match="dilate"):
        cov.evidence_outside(np.zeros((4, 4, 4)), np.zeros((4, 4, 4), bool), dilate=-1)
    with pytest.raises(TypeError, match="dilate"):
        cov.evidence_outside(np.zeros((4, 4, 4)), np.zeros((4, 4, 4), bool), dilate=1.0)
    with pytest.raises(ValueError, match="empty"):
        cov.coverage_curve([])
    bad = dict(item, nocs=item["nocs"].clone())
    bad["nocs"][0, 0, 3, 3] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        cov.aggregate_ground_truth(bad, 1)

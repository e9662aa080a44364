from mva_tutorial.evaluation.ablation import ABLATION, ablation_markdown, symmetry_ablation


def _rows(values, views=4):
    return [(m, views, "mean", v) for m, v in values.items()]


def test_the_gain_splits_into_the_ring_and_the_choice_of_types():
    iou = _rows({"ours_nosym": 0.50, "ours_cont": 0.545, "ours": 0.57, "dnp": 0.4})
    l1 = _rows({"ours_nosym": 2.5, "ours_cont": 2.4, "ours": 2.3})
    recs = symmetry_ablation(iou, l1)
    assert [r["method"] for r in recs] == list(ABLATION)  # dnp is not part of it
    assert [r["gain_over_identity"] for r in recs] == [0.0, 4.5, 7.0]
    md = ablation_markdown(recs)
    assert "| ours_cont | rot_cont_z only" in md and "| 0.545 | 2.40 | +4.5 |" in md
    assert "+7.0 IoU points" in md and "+4.5 come with the ring alone" in md
    assert "+2.5 with the five types (their choice per pixel" in md


def test_missing_methods_and_other_view_counts():
    iou = _rows({"ours": 0.6, "ours_nosym": 0.5}) + _rows({"ours_cont": 0.55}, views=1)
    recs = symmetry_ablation(iou, [])
    assert [r["method"] for r in recs] == ["ours_nosym", "ours"]  # no ours_cont at 4 views
    md = ablation_markdown(recs)
    assert "| - |" in md and "ring alone" not in md  # no split without ours_cont
    assert symmetry_ablation(_rows({"ours": 0.6}), [])[0]["gain_over_identity"] is None
    assert ablation_markdown(symmetry_ablation(_rows({"ours": 0.6}), [])) == ""

import torch

from mva_tutorial.ops.grid import cell_centers_torch, sample_distance_field, sample_volume


def test_sample_volume_exact_at_cell_centres():
    r = 8
    vol = torch.rand(2, 3, r, r, r, dtype=torch.float64)
    centres = cell_centers_torch(r, dtype=torch.float64)  # (R, R, R, 3) indexed x, y, z
    idx = torch.tensor([[0, 0, 0], [1, 2, 3], [7, 0, 5], [3, 6, 7]])
    pts = centres[idx[:, 0], idx[:, 1], idx[:, 2]][None].expand(2, -1, -1)
    got = sample_volume(vol, pts)  # (2, 4, 3)
    want = vol[:, :, idx[:, 0], idx[:, 1], idx[:, 2]].transpose(1, 2)
    assert torch.allclose(got, want, atol=1e-12)


def test_sample_volume_axis_order_and_zero_padding():
    r = 4
    vol = torch.zeros(1, 1, r, r, r)
    vol[0, 0, 3, 0, 0] = 1.0  # high x, low y, low z
    c = -0.5 + 3.5 / r
    pts = torch.tensor([[[c, -0.5 + 0.5 / r, -0.5 + 0.5 / r], [-c, c, c], [2.0, 0, 0]]])
    out = sample_volume(vol, pts)[0, :, 0]
    assert torch.allclose(out, torch.tensor([1.0, 0.0, 0.0]))


def test_distance_field_grows_outside():
    field = torch.zeros(1, 1, 4, 4, 4)
    pts = torch.tensor([[[0.0, 0.0, 0.0], [0.8, 0.0, 0.0]]])
    d = sample_distance_field(field, pts)
    assert torch.allclose(d, torch.tensor([[0.0, 0.3]]))

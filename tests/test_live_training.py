import torch

from mva_tutorial.ops.camera import intrinsics, sample_cameras
from mva_tutorial.training import live_training as ex


def _item(r=8, h=16):
    nocs = torch.zeros(2, 3, h, h)
    mask = torch.zeros(2, 1, h, h, dtype=torch.bool)
    mask[:, :, 4:12, 4:12] = True
    nocs[:, :, 4:12, 4:12] = 0.5 + 0.2 * torch.rand(2, 3, 8, 8)
    occ = torch.zeros(r, r, r, dtype=torch.bool)
    occ[3:6, 3:6, 3:6] = True
    return {"nocs": nocs, "rgb": torch.rand(2, 3, h, h), "mask": mask, "occupancy": occ,
            "symmetry": "identity"}


def test_ground_truth_volumes_and_refinement():
    vols = ex.ground_truth_volumes([_item(), _item()], n_views=2)
    assert vols["inputs"].shape == (2, 4, 8, 8, 8)
    assert vols["W_bar"].shape == (2, 8, 8, 8) and vols["occupancy"].dtype == torch.bool
    raw = ex.raw_splat_iou(vols["W_bar"], vols["occupancy"])
    assert raw.shape == (2,) and (raw >= 0).all() and (raw <= 1).all()
    model, losses = ex.train_refinement(vols["inputs"], vols["occupancy"], steps=25,
                                        batch_size=2)
    assert sum(losses[-5:]) < sum(losses[:5])  # the mean of the last 5 steps against the first 5
    assert ex.refined_iou(model, vols["inputs"], vols["occupancy"]).shape == (2,)


def test_train_renderer_loss_falls():
    torch.manual_seed(0)
    vol = torch.rand(2, 4, 8, 8, 8)
    K = torch.tensor(intrinsics(16), dtype=torch.float32).expand(2, 3, 3)
    cams = torch.tensor(sample_cameras(6, 0), dtype=torch.float32).reshape(2, 3, 4, 4)
    images = torch.rand(2, 3, 3, 16, 16) * 0.2 + 0.7
    renderer, losses = ex.train_renderer(vol, K, cams, images, steps=15, ray_grid=8,
                                         depth_samples=8, decoder_width=8)
    assert sum(losses[-5:]) < sum(losses[:5])  # the mean of the last 5 steps against the first 5

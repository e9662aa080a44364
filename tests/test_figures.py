import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from mva_tutorial import viz  # noqa: E402

RNG = np.random.default_rng(0)


def test_occupancy_to_mesh_lands_in_the_canonical_cube():
    r = 16
    g = np.zeros((r, r, r))
    g[4:8, 6:10, 2:12] = 1.0  # a box of cells
    mesh = viz.occupancy_to_mesh(g, 0.5)
    lo, hi = mesh.bounds
    # the 0.5 level lies half a cell outside the occupied cell centres
    assert np.allclose(lo, -0.5 + (np.array([4, 6, 2]) + 0.5) / r - 0.5 / r, atol=1e-6)
    assert np.allclose(hi, -0.5 + (np.array([7, 9, 11]) + 0.5) / r + 0.5 / r, atol=1e-6)
    assert mesh.is_watertight
    assert viz.occupancy_to_mesh(np.zeros((r, r, r))) is None


def test_plots_build():
    fig, axes = viz.plot_grid_slices([RNG.random((8, 8, 8)), RNG.random((3, 8, 8, 8))],
                                     ["a", "b"])
    assert len(axes) == 2
    ax = plt.figure().add_subplot(projection="3d")
    viz.plot_closure(ax, torch.tensor([[0.2, 0.1, 0.0]]), "rot4_z")
    viz.plot_mesh(ax, viz.occupancy_to_mesh(np.pad(np.ones((2, 2, 2)), 3)))
    viz.show_images([RNG.random((8, 8, 3)), torch.rand(3, 8, 8)], titles=["x", "y"])
    plt.close("all")


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_slices_along_each_axis(axis):
    g = np.zeros((6, 6, 6))
    g[1, 2, 3] = 1
    fig, axes = viz.plot_grid_slices([g], axis=axis, index=(1, 2, 3)[axis])
    img = axes[0].images[0].get_array()
    assert img.max() == 1  # the marked cell is in the drawn slice
    plt.close("all")

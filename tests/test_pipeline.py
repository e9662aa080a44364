import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402

from mva_tutorial.viz import plot_pipeline  # noqa: E402
from mva_tutorial.viz.pipeline import STAGES  # noqa: E402


def _texts(fig):
    return [t.get_text() for t in fig.axes[0].texts]


def test_every_notebook_has_its_part():
    assert sorted(s.notebook for s in STAGES) == list(range(1, 10))
    fig = plot_pipeline()
    texts = _texts(fig)
    for n in range(1, 10):
        assert any(f"notebook {n:02d}" in t for t in texts), n
    assert "you are here" not in texts
    plt.close(fig)


@pytest.mark.parametrize("n", [1, 5, 8, 9])
def test_highlight_marks_you_are_here(n):
    fig = plot_pipeline(highlight=n)
    assert _texts(fig).count("you are here") == 1
    plt.close(fig)


def test_highlight_unknown_notebook_raises():
    with pytest.raises(ValueError, match="the notebooks are"):
        plot_pipeline(highlight=10)

"""Shared test set-up: one thread setting for the whole run, the ``slow`` marker on the notebooks
and the browser test, and closing the figures a test opened.

``pytest`` runs everything (the README's line); ``pytest -m "not slow"`` is the fast inner loop
(the unit tests, without the notebooks, the browser, nbgrader and the long trainings).
"""

import sys

import pytest
import torch

# One intra-op thread for every test: the tiny tensors of the tests run faster on one thread, and
# results do not depend on which test module was imported last. Tests that measure the two-thread
# path set it themselves and restore it.
torch.set_num_threads(1)


def pytest_collection_modifyitems(config, items):
    """Mark every notebook cell (nbval) and the browser test ``slow``."""
    for item in items:
        if item.path.suffix == ".ipynb" or item.get_closest_marker("browser"):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def tiny_test():
    """The test split of the tiny dataset (5 input and 5 novel views per object), built into the
    cache on first use; shared by the evaluation tests."""
    from mva_tutorial.data import MVADataset

    return MVADataset("test", n_views=5, n_novel=5, config="tiny")


@pytest.fixture(autouse=True)
def _close_figures():
    """Close every matplotlib figure a test opened (figures pile up across tests otherwise)."""
    yield
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")

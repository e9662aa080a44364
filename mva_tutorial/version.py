"""The package version, in a module of its own so that any module can read it without
importing the package root (which lazily imports :mod:`mva_tutorial.models.pretrained`)."""

__version__ = "0.1.0"

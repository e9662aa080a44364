"""Progress bars: one switch for every job.

Every job that runs for more than a few seconds (training, evaluation, the dataset build, the
book, grading a class) shows a tqdm bar. ``--quiet`` on any of the commands turns them all
off, here and in the worker processes they start, through tqdm's own environment switch
``TQDM_DISABLE=1`` (which also works without the option). tqdm reads that variable once, when
it is imported, so every bar of the package asks :func:`progress_on` when it is made.

>>> import argparse
>>> p = argparse.ArgumentParser()
>>> add_quiet_argument(p)
>>> p.parse_args([]).quiet
False
"""

from __future__ import annotations

import argparse
import os

ENV = "TQDM_DISABLE"


class _Quiet(argparse.Action):
    def __call__(self, parser, namespace, values, option_string=None):
        os.environ[ENV] = "1"  # tqdm reads it; spawned workers inherit it
        setattr(namespace, self.dest, True)


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` the ``--quiet`` option (no progress bars)."""
    parser.add_argument("--quiet", action=_Quiet, nargs=0, default=False,
                        help="no progress bars (as TQDM_DISABLE=1)")


def progress_on(requested: bool = True) -> bool:
    """Whether to show a bar: ``requested`` (a caller's ``verbose`` or ``progress``) and not
    turned off by ``--quiet`` or ``TQDM_DISABLE``."""
    return bool(requested) and os.environ.get(ENV, "").strip().lower() in ("", "0", "false")

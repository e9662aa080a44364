"""The one way every command reports a user's error: one line ``PROG: error: MESSAGE`` on
stderr and exit status 2, no traceback. A user's error is what the package raises for bad
input (``ValueError``), a missing or unwritable file and a full disk (``OSError``, the package's
:class:`~mva_tutorial.files.DiskFullError` among them); anything else is a bug and keeps its
traceback.

>>> def job(n):
...     if n < 0:
...         raise ValueError("n must be >= 0")
...     return 0
>>> run_command("mva-tutorial demo", job, 1)
0
>>> import contextlib, io
>>> err = io.StringIO()
>>> with contextlib.redirect_stderr(err):
...     status = run_command("mva-tutorial demo", job, -1)
>>> status, err.getvalue()
(2, 'mva-tutorial demo: error: n must be >= 0\\n')
"""

from __future__ import annotations

import sys
from collections.abc import Callable

USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)


def run_command(prog: str, job: Callable[..., int], *args,
                errors: tuple[type[BaseException], ...] = USER_ERRORS) -> int:
    """``job(*args)``'s exit status, or 2 after one line ``PROG: error: MESSAGE`` on stderr
    when it raises one of ``errors``."""
    try:
        return job(*args)
    except errors as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2

"""Large memory pages for the evaluation's worker processes.

glibc's ``malloc`` serves every block above its ``mmap`` threshold (128 KiB to 32 MiB) with
fresh pages from the kernel and hands them back on ``free``. A forward pass of the models here
allocates and frees tensors of several MiB to 40 MiB dozens of times (the frustum features of
20 views are 20 x 16 x 32^3 floats), so each of them arrives as new pages, one minor page fault
per 4 KiB page. glibc's tunable ``glibc.malloc.hugetlb=1`` makes ``malloc`` ask the kernel for
transparent huge pages (``madvise(MADV_HUGEPAGE)``, 2 MiB each) for those blocks, which cuts
the faults of such a block by up to 512 times. The numbers do not change, only how the memory
is mapped.

A tunable is read once, when a process starts, so it is given to child processes through their
environment: :func:`large_pages_for_children` sets it while the evaluation's worker processes
start (:mod:`mva_tutorial.evaluation.workers`). Where the C library is not glibc, or the kernel
does not offer transparent huge pages (``/sys/kernel/mm/transparent_hugepage/enabled`` set to
``never``), the variable is ignored and nothing changes. Measured in ``docs/performance.md``.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["HUGE_PAGES_TUNABLE", "large_pages_for_children", "with_tunable"]

HUGE_PAGES_TUNABLE = "glibc.malloc.hugetlb=1"


def with_tunable(tunables: str | None, tunable: str = HUGE_PAGES_TUNABLE) -> str:
    """``tunables`` (a ``GLIBC_TUNABLES`` value, ``name=value`` pairs joined by ``:``) with
    ``tunable`` set, replacing an earlier value of the same name and keeping the others.

    >>> with_tunable(None)
    'glibc.malloc.hugetlb=1'
    >>> with_tunable("glibc.malloc.hugetlb=0:glibc.malloc.arena_max=2")
    'glibc.malloc.arena_max=2:glibc.malloc.hugetlb=1'
    """
    name = tunable.split("=", 1)[0]
    kept = [t for t in (tunables or "").split(":") if t and t.split("=", 1)[0] != name]
    return ":".join([*kept, tunable])


@contextlib.contextmanager
def large_pages_for_children() -> Iterator[None]:
    """Inside the block, processes this one starts get :data:`HUGE_PAGES_TUNABLE` in their
    ``GLIBC_TUNABLES`` (see the module); this process's environment is restored on exit."""
    before = os.environ.get("GLIBC_TUNABLES")
    os.environ["GLIBC_TUNABLES"] = with_tunable(before)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("GLIBC_TUNABLES", None)
        else:
            os.environ["GLIBC_TUNABLES"] = before

"""Tests for mva_tutorial.evaluation.allocator: the tunable reaches the child processes, the
parent's environment comes back unchanged, and with it a large tensor allocated and freed again and
again costs far fewer page faults (counted, not timed)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mva_tutorial.evaluation.allocator import (
    HUGE_PAGES_TUNABLE,
    large_pages_for_children,
    with_tunable,
)

# five 40 MB tensors allocated, touched and freed after one warm-up; prints the minor faults
CHILD = """
import os, resource, torch
x = torch.empty(10_000_000); x.fill_(1.0); del x
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    x = torch.empty(10_000_000); x.fill_(1.0); del x
print(os.environ.get("GLIBC_TUNABLES"), resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _child() -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                         check=True).stdout.split()
    return out[0], int(out[1])


def test_with_tunable_replaces_its_own_name_only():
    assert with_tunable("") == HUGE_PAGES_TUNABLE
    assert with_tunable("a.b=1:glibc.malloc.hugetlb=0") == "a.b=1:glibc.malloc.hugetlb=1"


def test_the_parents_environment_is_restored(monkeypatch):
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.arena_max=2")
    with large_pages_for_children():
        assert os.environ["GLIBC_TUNABLES"] == "glibc.malloc.arena_max=2:" + HUGE_PAGES_TUNABLE
    assert os.environ["GLIBC_TUNABLES"] == "glibc.malloc.arena_max=2"
    monkeypatch.delenv("GLIBC_TUNABLES")
    with pytest.raises(RuntimeError), large_pages_for_children():
        raise RuntimeError("the block fails")
    assert "GLIBC_TUNABLES" not in os.environ


def test_children_fault_far_less_with_large_pages(monkeypatch):
    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    thp = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    if not sys.platform.startswith("linux") or not thp.exists() or "[never]" in thp.read_text():
        pytest.skip("no transparent huge pages on this system")
    libc = os.confstr("CS_GNU_LIBC_VERSION") or ""  # "glibc 2.36"; the tunable is from 2.35
    if not libc.startswith("glibc ") or tuple(map(int, libc.split()[1].split(".")[:2])) < (2, 35):
        pytest.skip(f"no glibc.malloc.hugetlb tunable in {libc or 'this C library'}")
    _, plain = _child()
    with large_pages_for_children():
        seen, large = _child()
    assert seen == HUGE_PAGES_TUNABLE
    pages = 5 * 40_000_000 // 4096  # what five fresh 40 MB blocks touch in 4 KiB pages
    if plain < pages // 2:
        pytest.skip(f"this C library reuses the blocks already ({plain} faults)")
    assert large < plain // 4, (large, plain)

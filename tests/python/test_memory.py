"""The package's malloc setting (flexspace_rs/_memory.py): on glibc, blocks of
a few MB come from the heap after import (no fresh mmap per block), and the
opt-out leaves glibc's default (a fresh mmap per block) alone."""

import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
                                reason="glibc's malloc only")

# The number of mmapped blocks (mallinfo2().hblks) held while a 4 MB array lives.
PROBE = """
import ctypes, numpy as np, flexspace_rs
class Info(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                "fsmblks", "uordblks", "fordblks", "keepcost")]
mallinfo2 = ctypes.CDLL(None).mallinfo2
mallinfo2.restype = Info
before = mallinfo2().hblks
a = np.ones(1 << 19)
print(mallinfo2().hblks - before)
"""


def _mmapped_blocks(env_extra: dict) -> int:
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")} | env_extra
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True)
    return int(out.stdout.strip())


def test_large_blocks_come_from_the_heap_after_import_and_the_opt_out_keeps_glibcs_default():
    assert _mmapped_blocks({}) == 0
    assert _mmapped_blocks({"FLEXSPACE_MALLOC": "default"}) == 1


def test_the_setting_reports_what_it_did_and_yields_to_the_users_own(monkeypatch):
    from flexspace_rs import _memory

    assert _memory.keep_large_buffers() is True  # (again: the same values)
    monkeypatch.setenv("FLEXSPACE_MALLOC", "default")
    assert _memory.keep_large_buffers() is False
    monkeypatch.delenv("FLEXSPACE_MALLOC")
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    assert _memory.keep_large_buffers() is False

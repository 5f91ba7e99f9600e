"""keep_freed_memory: a freed image-sized block stays with the process for the next message
instead of being unmapped and faulted in again (glibc only; the services call it at start)."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc's mallopt"
)

# mmapped blocks (mallinfo2's hblks) while a 921 kB image-sized buffer is alive, before and
# after keep_freed_memory, in a fresh interpreter
PROBE = """
import ctypes
from common.node import keep_freed_memory

class MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2

def mapped_while_alive():
    before = libc.mallinfo2().hblks
    block = bytearray(640 * 480 * 3)
    during = libc.mallinfo2().hblks
    del block
    return during - before

print(mapped_while_alive(), keep_freed_memory(), mapped_while_alive())
"""


def test_an_image_sized_block_comes_from_the_heap_once_freed_memory_is_kept() -> None:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["1", "True", "0"]

"""glibc's mtrace around a script in a subprocess: every malloc of every library it logs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

MALLOC_DEBUG = "/lib/x86_64-linux-gnu/libc_malloc_debug.so.0"


def mtrace_run(script: str, trace: Path) -> tuple[str, list[tuple[str, int]], list[str]]:
    """Run ``script`` with libc_malloc_debug preloaded and MALLOC_TRACE = ``trace`` (the
    native hooks call mtrace()/muntrace() around what they trace). Returns its stdout, the
    (address, size) of each malloc logged and the addresses freed."""
    env = {**os.environ, "LD_PRELOAD": MALLOC_DEBUG, "MALLOC_TRACE": str(trace),
           "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = trace.read_text().splitlines()
    assert lines and lines[0].startswith("= Start")  # mtrace was active
    allocated = [(line.split()[-2], int(line.split()[-1], 16)) for line in lines if " + 0x" in line]
    freed = [line.split()[-1] for line in lines if " - 0x" in line]
    return out.stdout, allocated, freed

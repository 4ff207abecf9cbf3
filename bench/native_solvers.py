"""bench only: builds and loads ``_qp_shootout`` (bench/native/), ProxQP dense and qpOASES
called from C++, for the QP shoot-out's library-call comparison with the core's DAQP.

Needs the `bench` extra (proxsuite, cmeel-qpoases, cmeel-eigen, nanobind) and cmake + a C++
compiler; built once into bench/native/build (git-ignored), ~1.5 min.
"""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent / "native"
BUILD = HERE / "build"


def load(build: bool = True):
    """The module, built first if missing (``build``); raises RuntimeError saying why not."""
    if not any(BUILD.glob("_qp_shootout*.so")):
        if not build:
            raise RuntimeError("bench/native is not built")
        cmake = shutil.which("cmake")
        if cmake is None:
            raise RuntimeError("cmake is not installed (needed to build bench/native)")
        BUILD.mkdir(parents=True, exist_ok=True)
        generator = ["-G", "Ninja"] if shutil.which("ninja") else []
        for cmd in ([cmake, *generator, str(HERE), f"-DPython_EXECUTABLE={sys.executable}"],
                    [cmake, "--build", ".", "--parallel", "2"]):
            done = subprocess.run(cmd, cwd=BUILD, capture_output=True, text=True)
            if done.returncode:
                raise RuntimeError(f"building bench/native failed ({' '.join(cmd[:2])}):\n{done.stdout[-2000:]}"
                                   f"{done.stderr[-2000:]}")
    if str(BUILD) not in sys.path:
        sys.path.insert(0, str(BUILD))
    return importlib.import_module("_qp_shootout")

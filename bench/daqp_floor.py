"""bench only: the core's DAQP call on the shoot-out's recorded QPs, outside Python, and where
its time goes (docs/decisions.md, "The QP goal of 5x: DAQP's floor on these QPs").

    .venv/bin/python bench/daqp_floor.py [--records bench/qp_records] [--repeats 5] [--perf]

Writes the recorded QPs (``make bench`` records them; exp1..exp4, motion and redundancy
streams) to a binary file, compiles ``bench/native/daqp_floor.cpp`` and links it with the
core's own objects of ``src/native/qp.cpp`` and DAQP's C files (the build tree ``make test``
leaves, ``build/*/CMakeFiles/_native.dir``: the core's code, flags and arena), and runs it: median / p99 / max of each problem's fastest
solve over the repeats. ``--perf``: also under ``perf record``, printing DAQP's functions by
their share of the samples.
"""

from __future__ import annotations

import argparse
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "src"))

from leadthrough.io.qp_recording import load_recorded  # noqa: E402

EXPERIMENTS = ("exp1", "exp2", "exp3", "exp4")
TAGS = ("motion", "redundancy")
CXX_FLAGS = ["-O2", "-DNDEBUG", "-std=c++17"]


def dump(records: Path, out: Path) -> int:
    count = 0
    with out.open("wb") as f:
        for e, name in enumerate(EXPERIMENTS):
            recorded = load_recorded(records / f"{name}.npz")
            for t, tag in enumerate(TAGS):
                for r in recorded:
                    if r.tag != tag:
                        continue
                    qp, m = r.qp, r.qp.m
                    f.write(struct.pack("iii", 2 * e + t, qp.n, m))
                    for a in (qp.H, qp.g, qp.A[:m], np.r_[qp.x_lower, qp.lower[:m]], np.r_[qp.x_upper, qp.upper[:m]]):
                        f.write(np.ascontiguousarray(a, dtype=np.float64).tobytes())
                    count += 1
    return count


def core_objects() -> tuple[Path, list[Path]]:
    """DAQP's include directory and the core's objects of qp.cpp and DAQP's C files."""
    found = sorted(ROOT.glob("build/*/CMakeFiles/_native.dir"))
    if not found:
        sys.exit("daqp_floor: no core build in build/*/CMakeFiles/_native.dir (run make test first)")
    objects = found[-1]
    daqp = sorted(objects.glob("_deps/daqp-*/csrc/src/*.c.o"))
    include = sorted(objects.parent.parent.glob("_deps/daqp-*/csrc/include"))
    qp = objects / "src" / "native" / "qp.cpp.o"
    if not daqp or not include or not qp.is_file():
        sys.exit(f"daqp_floor: {objects} lacks qp.cpp.o or DAQP's objects (run make test first)")
    return include[-1], [qp, *daqp]


def build(work: Path) -> Path:
    include, objects = core_objects()
    exe = work / "daqp_floor"
    subprocess.run(["g++", *CXX_FLAGS, f"-I{ROOT / 'src/native'}", f"-I{include}",
                    str(ROOT / "bench/native/daqp_floor.cpp"), *map(str, objects), "-o", str(exe)], check=True)
    return exe


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=Path, default=ROOT / "bench" / "qp_records")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--perf", action="store_true", help="also profile with perf record")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        count = dump(args.records, work / "qps.bin")
        print(f"{count} recorded QPs from {args.records}")
        exe = build(work)
        subprocess.run([str(exe), str(work / "qps.bin"), str(args.repeats)], check=True)
        if args.perf:
            if shutil.which("perf") is None:
                sys.exit("daqp_floor: --perf needs perf (Debian: linux-perf)")
            data = work / "perf.data"
            subprocess.run(["perf", "record", "-q", "-o", str(data), str(exe), str(work / "qps.bin"),
                            str(4 * args.repeats)], check=True, stdout=subprocess.DEVNULL)
            report = subprocess.run(["perf", "report", "-i", str(data), "--no-children", "--stdio",
                                     "--fields", "overhead,sym"], check=True, capture_output=True, text=True).stdout
            rows = [line for line in report.splitlines() if line.strip() and line.strip()[0].isdigit()]
            print("\n".join(row.rstrip() for row in rows[:20]))


if __name__ == "__main__":
    main()

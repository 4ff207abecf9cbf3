"""Convert collision meshes MuJoCo cannot read (.dae, ...) to OBJ, through coal's loader."""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import numpy as np

from ..errors import RobotModelError

def mesh_to_obj(path: Path) -> Path:
    """An OBJ copy of ``path`` (cached by content hash in the temp directory), readable by MuJoCo."""
    import coal

    cache = Path(tempfile.gettempdir()) / "leadthrough-meshes"
    digest = hashlib.sha1(path.read_bytes()).hexdigest()[:16]
    target = cache / f"{path.stem}-{digest}.obj"
    if target.exists():
        return target
    try:
        mesh = coal.MeshLoader().load(str(path), np.ones(3))
    except Exception as exc:  # coal raises plain RuntimeErrors for unreadable files
        raise RobotModelError(f"cannot read collision mesh {path}: {exc}") from None
    vertices = np.asarray(mesh.vertices(), dtype=float).reshape(-1, 3)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    for i in range(mesh.num_tris):
        tri = mesh.tri_indices(i)
        lines.append(f"f {tri[0] + 1} {tri[1] + 1} {tri[2] + 1}")
    cache.mkdir(parents=True, exist_ok=True)
    # a unique temporary name: parallel processes may convert the same mesh at once
    with tempfile.NamedTemporaryFile("w", dir=cache, suffix=".tmp", delete=False) as fh:
        fh.write("\n".join(lines) + "\n")
    Path(fh.name).replace(target)
    return target

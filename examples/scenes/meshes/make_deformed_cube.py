"""Write deformed_cube.ply: a unit cube subdivided and deformed (twisted about z, rounded),
the "deformed cube" of the master's report's Fig. 4.12. Run: python make_deformed_cube.py"""

from pathlib import Path

import numpy as np
import trimesh

m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
for _ in range(4):
    m = m.subdivide()
v = m.vertices.copy()
# round the corners (blend towards a sphere), then twist about z by 30 degrees top to bottom
r = np.linalg.norm(v, axis=1, keepdims=True)
v = 0.75 * v + 0.25 * (0.62 * v / r)
ang = np.radians(30.0) * (v[:, 2] + 0.5)
c, s = np.cos(ang), np.sin(ang)
v[:, 0], v[:, 1] = c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]
out = trimesh.Trimesh(v, m.faces, process=False)
assert out.is_watertight
Path(__file__).with_name("deformed_cube.ply").write_bytes(out.export(file_type="ply"))
print(f"deformed_cube.ply: {len(out.vertices)} vertices, {len(out.faces)} triangles")

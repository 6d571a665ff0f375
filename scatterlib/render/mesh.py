"""Triangle meshes: reading PLY/OBJ files (trimesh) and building a bounding-volume hierarchy.

The BVH is built once in numpy (median split of triangle centroids along the longest axis,
at most ``LEAF`` triangles per leaf) and traversed by :mod:`scatterlib.render.intersect`.
Triangles are reordered so that every leaf holds a contiguous range.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scatterlib.render.schema import SceneError

LEAF = 4


def read_mesh(path: Path, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, faces (m, 3) int64) of a PLY or OBJ file."""
    if path.suffix.lower() not in (".ply", ".obj"):
        raise SceneError(f"{where}: {path.name}: only .ply and .obj meshes are read")
    if not path.is_file():
        raise SceneError(f"{where}: {path}: no such file")
    try:
        import trimesh

        m = trimesh.load(str(path), force="mesh", process=False)
        V = np.asarray(m.vertices, dtype=float)
        F = np.asarray(m.faces, dtype=np.int64)
    except Exception as exc:  # noqa: BLE001 - any reader failure is a bad input file
        raise SceneError(f"{where}: {path.name}: cannot read mesh: {exc}") from None
    if F.ndim != 2 or F.shape[0] == 0 or F.shape[1] != 3:
        raise SceneError(f"{where}: {path.name}: no triangles found")
    if not np.all(np.isfinite(V)):
        raise SceneError(f"{where}: {path.name}: non-finite vertex coordinates")
    return V, F


def is_closed(F: np.ndarray) -> bool:
    """Every edge shared by exactly two triangles."""
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool(np.all(counts == 2))


def build_bvh(tris: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BVH over triangles ``tris`` (m, 9).

    Returns:
        (reordered triangles (m, 9), node bounds (k, 6): min xyz, max xyz,
        node info (k, 3) int64: [first child or first triangle, triangle count (0 for an
        inner node), second child]); node 0 is the root, children indices are local.
    """
    m = tris.shape[0]
    lo = np.minimum(np.minimum(tris[:, 0:3], tris[:, 3:6]), tris[:, 6:9])
    hi = np.maximum(np.maximum(tris[:, 0:3], tris[:, 3:6]), tris[:, 6:9])
    cen = 0.5 * (lo + hi)
    order = np.arange(m)
    bounds: list = []
    info: list = []

    def build(start: int, end: int) -> int:
        idx = order[start:end]
        node = len(bounds)
        bounds.append(np.concatenate([lo[idx].min(axis=0), hi[idx].max(axis=0)]))
        info.append([start, end - start, -1])
        if end - start <= LEAF:
            return node
        c = cen[idx]
        axis = int(np.argmax(c.max(axis=0) - c.min(axis=0)))
        if c[:, axis].max() == c[:, axis].min():
            return node  # all centroids equal: keep as one (large) leaf
        srt = idx[np.argsort(c[:, axis], kind="stable")]
        order[start:end] = srt
        mid = start + (end - start) // 2
        info[node][1] = 0
        left = build(start, mid)
        right = build(mid, end)
        info[node][0] = left
        info[node][2] = right
        return node

    import sys

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 10000))
    try:
        build(0, m)
    finally:
        sys.setrecursionlimit(old)
    return tris[order].copy(), np.array(bounds, dtype=float), np.array(info, dtype=np.int64)

"""Mesh-level truths about the cloth, computed from its vertices alone (no renderer, no GL).

Tests use them to check the physics (self-intersection, fold-overs), the oracle planner uses
`top_coverage` as its objective. All take the (n², 3) vertex array of `SimWorld.cloth_vertices()`
and the flex's triangles (`triangles(model)`), so they work on a copy of the state as well.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

RASTER_M = 0.002  # top-view coverage raster cell (m): 200 cells across a 0.4 m cloth
RASTER_SHIFT = 4  # cv2.fillPoly fixed-point bits: vertices placed to 1/16 of a cell


def triangles(model: mujoco.MjModel) -> np.ndarray:
    """(T, 3) vertex indices of the first flex's triangles."""
    return model.flex_elem[: 3 * model.flex_elemnum[0]].reshape(-1, 3).copy()


def edges(model: mujoco.MjModel) -> np.ndarray:
    """(E, 2) vertex indices of the first flex's edges."""
    return model.flex_edge[: model.flex_edgenum[0]].copy()


def signed_areas(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Signed top-view (xy) area of every triangle."""
    a, b, c = (vertices[tris[:, k], :2] for k in range(3))
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def flipped_fraction(vertices: np.ndarray, rest: np.ndarray, tris: np.ndarray) -> float:
    """Share of triangles whose top-view winding is opposite to the flat cloth's: cloth that
    lies upside down (folded over), which no 2D push on the top layer can undo."""
    return float(np.mean(np.sign(signed_areas(vertices, tris)) != np.sign(signed_areas(rest, tris))))


def top_coverage(
    vertices: np.ndarray, tris: np.ndarray, center: tuple[float, float], extent: float = 1.2
) -> float:
    """Area (m²) the cloth covers seen from straight above, rasterised at `RASTER_M`.

    Orthographic, so it differs from the camera's pixel coverage by perspective only; rC
    computed from it (divide by the flat cloth's) agrees with the camera's to ~1 %.
    """
    cells = int(round(extent / RASTER_M))
    scale = (1 << RASTER_SHIFT) / RASTER_M
    origin = np.asarray(center, float) - extent / 2
    points = np.round((vertices[tris, :2] - origin) * scale).astype(np.int32)
    raster = np.zeros((cells, cells), np.uint8)
    cv2.fillPoly(raster, list(points), 1, lineType=cv2.LINE_8, shift=RASTER_SHIFT)
    return float(np.count_nonzero(raster)) * RASTER_M**2


def pierced_triangles(vertices: np.ndarray, tris: np.ndarray, mesh_edges: np.ndarray) -> int:
    """How many triangles a non-adjacent mesh edge passes through (the cloth crossing itself).

    Broad phase by bounding boxes on candidate pairs, exact segment–triangle test
    (Möller–Trumbore) on the survivors; edges sharing a vertex with the triangle are skipped.
    """
    tri_points = vertices[tris]  # (T, 3, 3)
    tri_lo, tri_hi = tri_points.min(axis=1), tri_points.max(axis=1)
    p, q = vertices[mesh_edges[:, 0]], vertices[mesh_edges[:, 1]]
    edge_lo, edge_hi = np.minimum(p, q), np.maximum(p, q)
    overlap = np.all((tri_lo[:, None] <= edge_hi[None]) & (edge_lo[None] <= tri_hi[:, None]), axis=2)
    t_index, e_index = np.nonzero(overlap)
    shares = (tris[t_index][:, :, None] == mesh_edges[e_index][:, None, :]).any(axis=(1, 2))
    t_index, e_index = t_index[~shares], e_index[~shares]
    if len(t_index) == 0:
        return 0
    a, b, c = (tri_points[t_index, k] for k in range(3))
    origin, direction = p[e_index], q[e_index] - p[e_index]
    ab, ac = b - a, c - a
    h = np.cross(direction, ac)
    det = np.einsum("ij,ij->i", ab, h)
    valid = np.abs(det) > 1e-15
    inv = np.where(valid, 1.0 / np.where(valid, det, 1.0), 0.0)
    s = origin - a
    u = inv * np.einsum("ij,ij->i", s, h)
    qv = np.cross(s, ab)
    v = inv * np.einsum("ij,ij->i", direction, qv)
    t = inv * np.einsum("ij,ij->i", ac, qv)
    hit = valid & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
    return int(len(np.unique(t_index[hit])))


def footprint_centre(vertices: np.ndarray) -> np.ndarray:
    """(2,) centre of the cloth's top-view bounding box: where the task builder centres it."""
    xy = vertices[:, :2]
    return (xy.min(axis=0) + xy.max(axis=0)) / 2


def height_std(vertices: np.ndarray) -> float:
    """Spread of vertex heights (m): 0 for flat cloth, grows with wrinkle height."""
    return float(np.std(vertices[:, 2]))


def height_rms(vertices: np.ndarray, rest_z: float) -> float:
    """RMS height (m) of the vertices above where they lie on flat cloth (`rest_z`): the mesh's
    own wrinkle height, what perception/height.py measures from depth, without rendering."""
    return float(np.sqrt(np.mean(np.maximum(vertices[:, 2] - rest_z, 0.0) ** 2)))

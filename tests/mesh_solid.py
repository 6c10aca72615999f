"""Point-in-solid for triangle meshes by the generalised winding number (numpy only).

The winding number of a closed, consistently oriented surface is 1 inside and 0
outside; for a surface with holes or overlapping shells it varies smoothly in between,
and ``w > 0.5`` is the robust inside test (Jacobson et al., 2013). It is the sum of the
signed solid angles of the triangles seen from the point, divided by 4 pi; each solid
angle comes from the Van Oosterom-Strackee formula.

``SolidGrid`` evaluates it once on a grid and answers queries by trilinear
interpolation, so a query costs a few array lookups instead of a sum over every
triangle.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def load_stl(path: str) -> np.ndarray:
    """Triangles (m, 3, 3) float64 of a binary STL file, in the file's units."""
    with open(path, "rb") as f:
        data = f.read()
    n = int(np.frombuffer(data, np.uint32, 1, 80)[0])
    rec = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
    return rec["v"].astype(np.float64)


def solid_angles(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Sum over triangles (m, 3, 3) of the signed solid angle (sr) seen from each of
    ``points`` (n, 3): Omega = 2 atan2(a.(b x c), |a||b||c| + (a.b)|c| + (a.c)|b| + (b.c)|a|),
    with a, b, c the vertices relative to the point. Returns (n,)."""
    p = points[:, None, :]
    a, b, c = tri[None, :, 0] - p, tri[None, :, 1] - p, tri[None, :, 2] - p
    la, lb, lc = (np.sqrt(np.einsum("nmk,nmk->nm", v, v)) for v in (a, b, c))
    det = (a[..., 0] * (b[..., 1] * c[..., 2] - b[..., 2] * c[..., 1])
           + a[..., 1] * (b[..., 2] * c[..., 0] - b[..., 0] * c[..., 2])
           + a[..., 2] * (b[..., 0] * c[..., 1] - b[..., 1] * c[..., 0]))
    den = (la * lb * lc + np.einsum("nmk,nmk->nm", a, b) * lc
           + np.einsum("nmk,nmk->nm", a, c) * lb + np.einsum("nmk,nmk->nm", b, c) * la)
    return 2.0 * np.arctan2(det, den).sum(axis=1)


def winding_numbers(points: np.ndarray, tri: np.ndarray, cluster: float = 0.06, beta: float = 3.0) -> np.ndarray:
    """Generalised winding number (n,) of the mesh ``tri`` (m, 3, 3) at ``points`` (n, 3).

    Triangles are grouped into cubes of side ``cluster`` (m). A group farther than
    ``beta`` times its radius from a point contributes its dipole term N.(c - p)/|c - p|^3
    (N: summed area vectors, c: area-weighted centroid), whose error falls as
    (radius / distance)^2; nearer groups are summed exactly. On random points in the
    torso mesh's box this differs from the exact sum by < 0.011.
    """
    points = np.asarray(points, np.float64)
    cen = tri.mean(axis=1)
    _, label = np.unique(np.floor((cen - cen.min(0)) / cluster).astype(np.int64), axis=0, return_inverse=True)
    label = label.ravel()
    omega = np.zeros(len(points))
    for k in range(label.max() + 1):
        t = tri[label == k]
        nvec = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        area = np.linalg.norm(nvec, axis=1)
        c = (t.mean(axis=1) * area[:, None]).sum(0) / max(area.sum(), 1e-30)
        radius = np.linalg.norm(t.reshape(-1, 3) - c, axis=1).max()
        r = c - points
        d = np.linalg.norm(r, axis=1)
        far = d > beta * radius
        omega[far] += (r[far] @ nvec.sum(0)) / d[far] ** 3
        near = np.nonzero(~far)[0]
        t32 = t.astype(np.float32)
        step = max(1, 65536 // len(t))
        for s in range(0, len(near), step):
            j = near[s:s + step]
            omega[j] += solid_angles(points[j].astype(np.float32), t32)
    return omega / (4.0 * np.pi)


class SolidGrid:
    """Winding number of one mesh on a regular grid, queried by trilinear interpolation.

    The winding number is computed exactly (``winding_numbers``) on a coarse grid of
    spacing ``coarse`` (m), padded one cell beyond the mesh's bounds. Coarse cells whose
    corners are not all on one side of 0.5 (the surface passes through them), and with
    ``grow`` their neighbours too, are refined by ``refine``; elsewhere the fine grid takes the coarse
    interpolation. Points outside the grid are outside the solid. So the surface is
    placed to within about half a fine cell, and only features thinner than a coarse
    cell, away from any resolved surface, can be missed. ``refined_nodes`` counts the
    fine nodes computed exactly.
    """

    def __init__(self, tri: np.ndarray, coarse: float = 0.02, refine: int = 2, grow: bool = True):
        self.tri = tri
        lo = tri.reshape(-1, 3).min(0) - coarse
        n = np.ceil((tri.reshape(-1, 3).max(0) + coarse - lo) / coarse).astype(int) + 1
        axes = [lo[i] + coarse * np.arange(n[i]) for i in range(3)]
        nodes = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        wc = winding_numbers(nodes, tri).reshape(n)
        self.lo, self.h = lo, coarse / refine
        self.shape = tuple((n - 1) * refine + 1)
        # Fine grid by trilinear interpolation of the coarse one ...
        self.w = self._interp(wc, lo, coarse, self._nodes(self.lo, self.h, self.shape))
        # ... then exact values in cells the surface crosses (and their neighbours).
        inside = wc > 0.5
        cells = np.zeros(tuple(n - 1), bool)
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    corner = inside[dx:n[0] - 1 + dx, dy:n[1] - 1 + dy, dz:n[2] - 1 + dz]
                    cells |= corner != inside[:-1, :-1, :-1]
        grown = cells.copy()
        for ax in range(3 if grow else 0):
            for sh in (-1, 1):
                grown |= np.roll(cells, sh, axis=ax) & self._no_wrap(cells.shape, ax, sh)
        mark = np.zeros(self.shape, bool)
        for idx in np.argwhere(grown):
            s = idx * refine
            mark[s[0]:s[0] + refine + 1, s[1]:s[1] + refine + 1, s[2]:s[2] + refine + 1] = True
        fine = np.argwhere(mark)
        self.w[tuple(fine.T)] = winding_numbers(self.lo + self.h * fine, tri)
        self.refined_nodes = len(fine)

    @staticmethod
    def _no_wrap(shape, ax, sh):
        ok = np.ones(shape, bool)
        sl = [slice(None)] * 3
        sl[ax] = 0 if sh == 1 else -1
        ok[tuple(sl)] = False
        return ok

    @staticmethod
    def _nodes(lo, h, shape):
        axes = [lo[i] + h * np.arange(shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1)

    @staticmethod
    def _interp(w, lo, h, points):
        """Trilinear interpolation of grid values w at points (..., 3); 0 outside the grid."""
        u = (np.asarray(points) - lo) / h
        flat = ndimage.map_coordinates(w, u.reshape(-1, 3).T, order=1, mode="constant", cval=0.0)
        return flat.reshape(u.shape[:-1])

    def winding(self, points: np.ndarray) -> np.ndarray:
        """Interpolated winding number at points (..., 3), mesh frame, m."""
        return self._interp(self.w, self.lo, self.h, np.asarray(points, np.float64))

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Bool (...,): the point lies in the solid (winding number > 0.5)."""
        return self.winding(points) > 0.5

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corner (3,) of the grid, mesh frame, m: outside it no point
        is in the solid."""
        return self.lo, self.lo + self.h * (np.array(self.shape) - 1)

    def exact_inside(self, points: np.ndarray) -> np.ndarray:
        """Bool (k,): the exact winding number at ``points`` (k, 3) is above 0.5. A call
        costs tens of milliseconds before the first point: pass the points in one batch."""
        return winding_numbers(points, self.tri) > 0.5

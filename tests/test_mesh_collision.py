"""The torso and pedestal primitives against the Rethink collision meshes.

The reference verdict takes the right arm's own collision capsules exactly as the
compiled MJCF has them (poses from C MuJoCo ``mj_kinematics``) and asks whether any
point of them lies inside the torso or pedestal mesh solid. Point-in-solid is the
generalised winding number > 0.5 (``tests/mesh_solid.py``): the torso mesh is not
watertight, so ray parity would be wrong. The upper and lower shoulder are left out on
both sides: they sit on the mount, inside the torso, and the MJCF excludes them too.

Our verdict is C MuJoCo's contact list on the MJCF with the ``authors`` collision set.
Both run on the same 2000 uniform random (j1, j2, j4) within the joint limits, the other
joints at 0.

Tolerance. Each arm capsule is sampled on its surface at about 1 cm spacing; between
samples a curved capsule surface (radius >= 0.04 m) can sink into a flat face by at
most s^2 / (8 r) ~ 0.3 mm, so sampling misses no contact deeper than that. The winding
number is read by trilinear interpolation from a grid of 1 cm spacing in the cells the
surface crosses (2 cm elsewhere), which places the mesh surface to within about half a fine cell,
~5 mm. A config that grazes a mesh by less than ~5 mm may go either way; such configs
are a small share of the 2000, well inside the 95 % agreement asked for.
"""

from __future__ import annotations

import os
import sys

import mujoco
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from mesh_solid import SolidGrid, load_stl, winding_numbers  # noqa: E402

from envs import baxter_reach  # noqa: E402

MESH_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "meshes")
MESHES = ("base_link_collision.STL", "pedestal_link_collision.STL")
ON_MOUNT = ("r_upper_shoulder", "r_lower_shoulder")
N_CONFIGS = 2000
SPACING = 0.01  # m, between surface samples of an arm capsule
RAISED = -1.5  # rad: j2 below this is the raised-shoulder subset


def capsule_surface(radius: float, half: float, spacing: float = SPACING) -> np.ndarray:
    """Points (k, 3) on a capsule's surface in its own frame (axis z, m), about
    ``spacing`` apart: rings on the cylinder, a Fibonacci lattice on each cap."""
    n_ring = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    phi = 2 * np.pi * np.arange(n_ring) / n_ring
    zs = np.linspace(-half, half, max(2, int(np.ceil(2 * half / spacing)) + 1))
    cyl = np.stack([np.broadcast_to(radius * np.cos(phi), (len(zs), n_ring)),
                    np.broadcast_to(radius * np.sin(phi), (len(zs), n_ring)),
                    np.broadcast_to(zs[:, None], (len(zs), n_ring))], -1).reshape(-1, 3)
    n_cap = max(8, int(np.ceil(2 * np.pi * radius**2 / spacing**2)))
    k = np.arange(n_cap) + 0.5
    cz = k / n_cap  # uniform in height on a hemisphere = uniform in area
    ang = np.pi * (1 + 5**0.5) * k
    rho = np.sqrt(1 - cz**2)
    cap = radius * np.stack([rho * np.cos(ang), rho * np.sin(ang), cz], -1)
    top = cap + [0, 0, half]
    bottom = cap * [1, 1, -1] - [0, 0, half]
    return np.concatenate([cyl, top, bottom])


def arm_geoms(model: mujoco.MjModel) -> list[int]:
    """Right-arm collision geoms except the two on the mount."""
    ids = [g for g in range(model.ngeom)
           if model.geom(g).name.startswith(baxter_reach.ARM_GEOM_PREFIX) and model.geom(g).name not in ON_MOUNT]
    assert all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE for g in ids)
    return ids


def random_configs(model: mujoco.MjModel, n: int = N_CONFIGS, seed: int = 0) -> np.ndarray:
    """(n, 7) joint vectors: j1, j2, j4 uniform within the joint limits, the rest 0."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 7))
    for j in baxter_reach.CONTROLLED_JOINTS:
        q[:, j] = rng.uniform(*model.jnt_range[j], n)
    return q


def reference_verdict(model: mujoco.MjModel, configs: np.ndarray, solids) -> np.ndarray:
    """(n,) bool: some surface sample of an arm capsule lies inside a mesh solid."""
    geoms = arm_geoms(model)
    local = [capsule_surface(model.geom_size[g, 0], model.geom_size[g, 1]) for g in geoms]
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(local)])
    local = np.concatenate(local)
    base = model.body("base").id
    data = mujoco.MjData(model)
    boxes = [(s.lo, s.lo + s.h * (np.array(s.shape) - 1)) for s in solids]
    out = np.zeros(len(configs), bool)
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        rot = data.geom_xmat[geoms].reshape(-1, 3, 3)[owner]
        world = data.geom_xpos[geoms][owner] + np.einsum("kij,kj->ki", rot, local)
        # into the torso (mesh) frame
        pts = (world - data.xpos[base]) @ data.xmat[base].reshape(3, 3)
        for solid, (lo, hi) in zip(solids, boxes):
            near = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
            if len(near) and solid.inside(near).any():
                out[i] = True
                break
    return out


def model_verdict(model: mujoco.MjModel, configs: np.ndarray) -> np.ndarray:
    """(n,) bool: C MuJoCo finds a penetrating contact of an arm geom."""
    arm = {g for g in range(model.ngeom) if model.geom(g).name.startswith(baxter_reach.ARM_GEOM_PREFIX)}
    data = mujoco.MjData(model)
    out = np.zeros(len(configs), bool)
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        out[i] = any(c.dist < 0 and (c.geom1 in arm or c.geom2 in arm) for c in data.contact[: data.ncon])
    return out


def compare(ours: np.ndarray, ref: np.ndarray, raised: np.ndarray) -> dict:
    """Agreement and collision fractions, overall and on the raised subset."""
    return {
        "agreement": float(np.mean(ours == ref)),
        "ours": float(ours.mean()), "reference": float(ref.mean()),
        "ours_raised": float(ours[raised].mean()), "reference_raised": float(ref[raised].mean()),
        "n": len(ref), "n_raised": int(raised.sum()),
    }


def describe(fig: dict) -> str:
    return (f"mesh test on {fig['n']} configs: agreement {fig['agreement']:.1%}; collision fraction "
            f"ours {fig['ours']:.1%} vs meshes {fig['reference']:.1%}; with j2 < {RAISED} "
            f"({fig['n_raised']} configs) ours {fig['ours_raised']:.1%} vs meshes {fig['reference_raised']:.1%}")


@pytest.fixture(scope="module")
def solids():
    # grow=False: refining only the cells the surface crosses gives the same verdict on
    # all 2000 configs as also refining their neighbours, at about half the cost.
    return [SolidGrid(load_stl(os.path.join(MESH_DIR, name)), grow=False) for name in MESHES]


def test_capsule_surface_samples():
    """Samples lie on the capsule surface and cover it at about the spacing."""
    r, h = 0.06, 0.1
    p = capsule_surface(r, h)
    axis = np.clip(p[:, 2], -h, h)
    dist = np.linalg.norm(p - np.stack([0 * axis, 0 * axis, axis], -1), axis=1)
    np.testing.assert_allclose(dist, r, atol=1e-12)
    rng = np.random.default_rng(0)
    probe = capsule_surface(r, h, spacing=0.002)[rng.choice(4000, 500)]
    gap = np.min(np.linalg.norm(probe[:, None] - p[None], axis=-1), axis=1)
    assert gap.max() < SPACING


def cube_mesh(n: int) -> np.ndarray:
    """Triangles (12 n^2, 3, 3) of the unit cube [0, 1]^3, each face an n x n grid,
    normals outward."""
    u = np.linspace(0.0, 1.0, n + 1)
    tris = []
    for axis in range(3):
        for side in (0.0, 1.0):
            for i in range(n):
                for j in range(n):
                    quad = []
                    for a, b in ((u[i], u[j]), (u[i + 1], u[j]), (u[i + 1], u[j + 1]), (u[i], u[j + 1])):
                        p = np.insert([a, b], axis, side)
                        quad.append(p)
                    q = np.array(quad)
                    # (a, b) axes run in the cyclic order after `axis`: flip where that
                    # order points the normal inward
                    inward = (side == 0.0) != (axis == 1)
                    t = [q[[0, 1, 2]], q[[0, 2, 3]]]
                    tris += [x[::-1] for x in t] if inward else t
    return np.array(tris)


def test_winding_number_of_a_closed_box():
    """Winding number 1 inside and 0 outside a closed cube, also 1 mm from a face:
    exactly, and with the far-field clusters (which here serve most of the cube)."""
    tri = cube_mesh(8)
    pts = np.array([[0.5, 0.5, 0.5], [0.1, 0.9, 0.2], [2.0, 0.5, 0.5], [0.3, 0.6, 0.999], [0.3, 0.6, 1.001],
                    [0.999, 0.45, 0.7], [1.001, 0.45, 0.7]])
    expected = [1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]
    exact = winding_numbers(pts, tri, cluster=10.0)  # one cluster, always near: the exact sum
    np.testing.assert_allclose(exact, expected, atol=1e-4)  # float32 sums
    clustered = winding_numbers(pts, tri, cluster=0.25, beta=3.0)
    np.testing.assert_allclose(clustered, expected, atol=0.02)
    # the grid places the surface to within half a fine cell (0.0125 m here)
    probe = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [0.3, 0.6, 0.98], [0.3, 0.6, 1.02], [0.02, 0.5, 0.5],
                      [-0.02, 0.5, 0.5]])
    grid = SolidGrid(cube_mesh(2), coarse=0.05)
    assert grid.inside(probe).tolist() == [True, False, True, False, True, False]
    assert grid.refined_nodes > 0


def test_primitives_match_the_meshes(solids, capsys):
    model = baxter_reach.load_model("authors")
    configs = random_configs(model)
    ref = reference_verdict(model, configs, solids)
    ours = model_verdict(model, configs)
    fig = compare(ours, ref, configs[:, 1] < RAISED)
    line = describe(fig)
    with capsys.disabled():
        print("\n" + line)
    assert fig["agreement"] >= 0.95, line
    assert abs(fig["ours"] - fig["reference"]) <= 0.02, line
    assert abs(fig["ours_raised"] - fig["reference_raised"]) <= 0.02, line
    assert 0.02 < fig["reference"] < 0.5, line  # the test sees contacts at all

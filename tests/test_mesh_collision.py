"""The collision model against Rethink's collision model of Baxter.

The reference is Rethink's: the torso and pedestal collision meshes
(``tests/data/meshes/``) and the URDF's collision cylinders of the right arm
(``tests/baxter_urdf.py``), posed by a numpy forward kinematics of the URDF's joints,
independent of MuJoCo. It is not the authors' simulator scene, whose collision shapes
are not known here. Our verdict is C MuJoCo's contact list on the MJCF with the
``authors`` collision set.

The whole model (our arm capsules and obstacles) is compared with the reference
(``test_the_model_matches_rethinks_collision_model*``), and each half alone: our arm
capsules against the cylinders, both against the meshes
(``test_the_arm_capsules_match_the_urdf_cylinders``), and our obstacles against the
meshes, the arm shaped as our capsules on both sides (``test_obstacles_match_the_meshes``).
The arm capsules lie on the URDF's cylinders with their radius; where a cylinder ends
its capsule stops short by ``CAPSULE_ENDS`` (``test_arm_capsules_lie_on_the_urdf_cylinders``).
The upper and lower shoulder are left out on both sides: they sit on the mount, inside
the torso, and the MJCF excludes them too.

Point in solid is the generalised winding number > 0.5 (``tests/mesh_solid.py``): the
torso mesh is not watertight, so ray parity would be wrong. It is read from a grid
where the grid is clear (below DOUBT or above SURE) and summed exactly over the
mesh's triangles in between, so the verdict is the exact one at the sample points
(widening that band to 0.01..0.999 changes no verdict on 2000 task poses). Each arm
surface is sampled at about 1 cm. Between samples a curved surface of radius >= 0.04 m
can sink into a flat face by at most s^2 / (8 r) ~ 0.3 mm unseen, but past a mesh edge
or corner by up to about half the spacing; so a pose with samples in doubt and none
inside is sampled again at 2.5 mm. On the task's and raised-shoulder poses this gives
the verdict of sampling every pose at 5 mm (it changes 7 of 8000 task verdicts from the
1 cm one).

Samples: N_TASK uniform random (j1, j2, j4) within the joint limits, the other joints
at 0 (the task's poses), and N_RAISED more with the shoulder raised (j2 < -1.5), where
the arm passes the head. The raised arm rarely touches the meshes (0.2% of those
poses), hence their number.

Mutants: every obstacle 1 cm thinner, and the model without each obstacle group, are
run through the same checks; those the task can tell apart must fail one that the
model passes (``test_wrong_models_fail``), and ``test_the_task_cannot_tell_the_other_groups``
shows why the task's poses cannot tell the others.
"""

from __future__ import annotations

import copy
import os
import sys

import mujoco
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import baxter_urdf  # noqa: E402
from mesh_solid import SolidGrid, load_stl, winding_numbers  # noqa: E402

from envs import baxter_reach  # noqa: E402

MESH_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "meshes")
MESHES = ("base_link_collision.STL", "pedestal_link_collision.STL")
ON_MOUNT = ("right_upper_shoulder", "right_lower_shoulder")
# URDF link -> the MJCF geom that stands for its collision cylinder
ARM_GEOMS = {
    "right_upper_shoulder": "r_upper_shoulder", "right_lower_shoulder": "r_lower_shoulder",
    "right_upper_elbow": "r_upper_elbow", "right_upper_elbow_visual": "r_upper_elbow_long",
    "right_lower_elbow": "r_lower_elbow", "right_upper_forearm": "r_upper_forearm",
    "right_upper_forearm_visual": "r_upper_forearm_long", "right_lower_forearm": "r_lower_forearm",
    "right_wrist": "r_wrist", "right_hand": "r_hand",
}
REFERENCE_LINKS = tuple(link for link in ARM_GEOMS if link not in ON_MOUNT)
# How far (in radii) each arm capsule's segment stops short of its cylinder's lower
# and upper flat end (link z). 3/4 where the cylinder ends: the rounded end then deviates
# from the flat end by at most r/4, on the axis (past it) and at the rim (short of it).
# 0 where a coaxial cylinder of the same radius continues the link. 1/4 at the wrist's
# end at the hand: the thinner hand leaves the wrist's rim exposed there.
CAPSULE_ENDS = {
    "right_upper_shoulder": (0.0, 0.0), "right_lower_shoulder": (0.0, 0.0),
    "right_upper_elbow": (0.75, 0.0), "right_upper_elbow_visual": (0.0, 0.75),
    "right_lower_elbow": (0.75, 0.75), "right_upper_forearm": (0.75, 0.0),
    "right_upper_forearm_visual": (0.0, 0.75), "right_lower_forearm": (0.75, 0.75),
    "right_wrist": (0.75, 0.25), "right_hand": (0.0, 0.75),
}
# The MJCF's obstacles (envs/assets/baxter.xml), by the part of the meshes each stands for.
OBSTACLE_GROUPS = {
    "column": ("torso_column",),
    "shoulders": ("torso_shoulder_low", "torso_shoulder_high", "torso_bar_front"),
    "back": ("torso_back_right", "torso_back_left"),
    "ridge": ("torso_ridge",),
    "neck": ("torso_neck",),
    "post": ("torso_post",),
    "head": ("torso_head", "torso_head_rim_back", "torso_head_rim_front"),
    "plate": ("pedestal_plate_a", "pedestal_plate_b"),
    "feet": ("pedestal_foot_back_right", "pedestal_foot_back_left", "pedestal_foot_front_right",
             "pedestal_foot_front_left"),
}
# Removing one of these changes the collision verdict at task poses. The task reaches
# the back and ridge only through the shoulder block, stays clear of the neck and post,
# and no pose at all reaches the pedestal's plate and feet
# (test_the_task_cannot_tell_the_other_groups).
TASK_GROUPS = ("column", "shoulders", "head")
BEHIND_SHOULDERS = ("back", "ridge")
CLEAR_OF_TASK = ("neck", "post")
UNREACHABLE = ("plate", "feet")
N_TASK = 8000  # (j1, j2, j4) poses: one standard error of recall or precision is about 0.006
N_RAISED = 32000  # of them with j2 < RAISED: about 57 collide with the meshes
NEAR = 0.02  # m: "near a group" in test_the_task_cannot_tell_the_other_groups
SPACING = 0.01  # m, between surface samples of an arm link
RAISED = -1.5  # rad: j2 below this raises the shoulder
# Lower bounds of recall, precision and agreement, per sample
LIMITS = {
    "task": {"recall": 0.95, "precision": 0.95, "agreement": 0.985},
    "raised": {"recall": 0.9, "precision": 0.9},
}
# Grid winding numbers above SURE are inside, below DOUBT outside; in between, exact.
SURE, DOUBT = 0.9, 0.1


# --------------------------------------------------------------------------------------
# The arm's surface, the reference verdict and ours
# --------------------------------------------------------------------------------------


def ring_points(radius: float, half: float, spacing: float) -> np.ndarray:
    """Points (k, 3) on the side of a cylinder (axis z, centred, m), about ``spacing`` apart."""
    n_ring = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    phi = 2 * np.pi * np.arange(n_ring) / n_ring
    zs = np.linspace(-half, half, max(2, int(np.ceil(2 * half / spacing)) + 1))
    return np.stack([np.broadcast_to(radius * np.cos(phi), (len(zs), n_ring)),
                     np.broadcast_to(radius * np.sin(phi), (len(zs), n_ring)),
                     np.broadcast_to(zs[:, None], (len(zs), n_ring))], -1).reshape(-1, 3)


def capsule_surface(radius: float, half: float, spacing: float = SPACING) -> np.ndarray:
    """Points (k, 3) on a capsule's surface in its own frame (axis z, m), about
    ``spacing`` apart: rings on the cylinder, a Fibonacci lattice on each cap."""
    n_cap = max(8, int(np.ceil(2 * np.pi * radius**2 / spacing**2)))
    k = np.arange(n_cap) + 0.5
    cz = k / n_cap  # uniform in height on a hemisphere = uniform in area
    ang = np.pi * (1 + 5**0.5) * k
    rho = np.sqrt(1 - cz**2)
    cap = radius * np.stack([rho * np.cos(ang), rho * np.sin(ang), cz], -1)
    return np.concatenate([ring_points(radius, half, spacing), cap + [0, 0, half], cap * [1, 1, -1] - [0, 0, half]])


def cylinder_surface(radius: float, half: float, spacing: float = SPACING) -> np.ndarray:
    """Points (k, 3) on a closed cylinder's surface in its own frame (axis z, m), about
    ``spacing`` apart: rings on the side, a sunflower lattice on each flat end."""
    n_disc = max(8, int(np.ceil(np.pi * radius**2 / spacing**2)))
    k = np.arange(n_disc) + 0.5
    rho, ang = radius * np.sqrt(k / n_disc), np.pi * (1 + 5**0.5) * k
    disc = np.stack([rho * np.cos(ang), rho * np.sin(ang), np.zeros(n_disc)], -1)
    return np.concatenate([ring_points(radius, half, spacing), disc + [0, 0, half], disc - [0, 0, half]])


def capsule_on_cylinder(link: str) -> tuple[float, float, float]:
    """(radius, half-length, z of the centre in the link's frame), m, of the capsule that
    CAPSULE_ENDS puts on the link's URDF cylinder; half-length 0 is a sphere."""
    radius, length, centre = baxter_urdf.CYLINDERS[link]
    short_lo, short_hi = CAPSULE_ENDS[link]
    lo, hi = centre - length / 2 + short_lo * radius, centre + length / 2 - short_hi * radius
    if lo > hi:
        lo = hi = (lo + hi) / 2
    return radius, (hi - lo) / 2, (hi + lo) / 2


def arm_surface(link: str, shape: str, spacing: float) -> np.ndarray:
    """Points (k, 3) on the link's collision shape in its own frame, m: its URDF
    cylinder (``shape="cylinders"``) or our capsule on it (``"capsules"``)."""
    if shape == "cylinders":
        radius, length, centre = baxter_urdf.CYLINDERS[link]
        return cylinder_surface(radius, length / 2, spacing) + [0.0, 0.0, centre]
    radius, half, centre = capsule_on_cylinder(link)
    return capsule_surface(radius, half, spacing) + [0.0, 0.0, centre]


def reference_verdict(configs: np.ndarray, solids, shape: str = "cylinders", spacing: float = SPACING,
                      refine: bool = True, chunk: int = 100) -> np.ndarray:
    """(n,) bool: some surface sample of the arm's links (shaped as ``shape``, see
    ``arm_surface``, ``spacing`` m apart) at joint vectors ``configs`` (n, 7) lies inside
    a mesh solid. With ``refine``, a pose that comes near a mesh's surface (some sample
    in doubt) without a sample inside is sampled again at a quarter of the spacing."""
    local, reach = {}, {}
    for link in REFERENCE_LINKS:
        local[link] = arm_surface(link, shape, spacing)
        reach[link] = np.linalg.norm(local[link], axis=1).max()
    boxes = [s.bounds() for s in solids]
    out = np.zeros(len(configs), bool)
    doubtful = [[] for _ in solids]  # (pose, point) pairs the grid cannot settle
    for start in range(0, len(configs), chunk):
        poses = baxter_urdf.link_poses(configs[start:start + chunk])
        for link in REFERENCE_LINKS:
            rot, pos = poses[link]
            for solid, (lo, hi), pending in zip(solids, boxes, doubtful):
                # only poses whose link can reach into the grid's box
                near = np.nonzero(np.all((pos > lo - reach[link]) & (pos < hi + reach[link]), axis=1))[0]
                pts = pos[near, None] + local[link] @ rot[near].transpose(0, 2, 1)
                w = solid.winding(pts)
                out[start + near] |= np.any(w > SURE, axis=1)
                pose, k = np.nonzero((w > DOUBT) & (w <= SURE))
                pending.append((start + near[pose], pts[pose, k]))
    in_doubt = np.zeros(len(configs), bool)
    for solid, pending in zip(solids, doubtful):
        pose, pts = np.concatenate([p for p, _ in pending]), np.concatenate([x for _, x in pending])
        open_ = ~out[pose]
        in_doubt[pose[open_]] = True
        if open_.any():
            out[pose[open_][solid.exact_inside(pts[open_])]] = True
    again = np.nonzero(in_doubt & ~out)[0]
    if refine and len(again):
        out[again] = reference_verdict(configs[again], solids, shape, spacing / 4, refine=False,
                                       chunk=max(1, chunk // 16))
    return out


def model_verdict(model: mujoco.MjModel, configs: np.ndarray) -> np.ndarray:
    """(n,) bool: C MuJoCo finds a penetrating contact of an arm geom."""
    arm = np.array([model.geom(g).name.startswith(baxter_reach.ARM_GEOM_PREFIX) for g in range(model.ngeom)])
    data = mujoco.MjData(model)
    out = np.zeros(len(configs), bool)
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        pair = data.contact.geom[: data.ncon]
        out[i] = np.any((data.contact.dist[: data.ncon] < 0) & (arm[pair[:, 0]] | arm[pair[:, 1]]))
    return out


def figures(ours: np.ndarray, ref: np.ndarray) -> dict:
    """Recall and precision of our collision verdict against the reference's, and the
    share of poses where the two agree."""
    hit = np.sum(ours & ref)
    return {"recall": hit / max(ref.sum(), 1), "precision": hit / max(ours.sum(), 1),
            "agreement": float(np.mean(ours == ref)), "reference": int(ref.sum()), "ours": int(ours.sum()),
            "n": len(ref)}


def describe(fig: dict) -> str:
    return (f"recall {fig['recall']:.3f} precision {fig['precision']:.3f} agreement {fig['agreement']:.4f} "
            f"(collisions: {fig['ours']} ours, {fig['reference']} reference, of {fig['n']})")


def failed_checks(figs: dict) -> set:
    """The checks of LIMITS that figures {sample: figures} do not meet, as 'sample recall'."""
    return {f"{sample} {key}" for sample, fig in figs.items() for key, low in LIMITS[sample].items()
            if fig[key] < low}


# --------------------------------------------------------------------------------------
# Samples and mutants
# --------------------------------------------------------------------------------------


def task_configs(model: mujoco.MjModel, n: int, seed: int, raised: bool = False) -> np.ndarray:
    """(n, 7) joint vectors: j1, j2, j4 uniform within the joint limits (j2 below RAISED
    if ``raised``), the rest 0."""
    rng = np.random.default_rng(seed)
    q = np.zeros((n, 7))
    for j in baxter_reach.CONTROLLED_JOINTS:
        q[:, j] = rng.uniform(*model.jnt_range[j], n)
    if raised:
        q[:, 1] = rng.uniform(model.jnt_range[1, 0], RAISED, n)
    return q


def group_distances(model: mujoco.MjModel, configs: np.ndarray, groups, reach: float = 0.3) -> np.ndarray:
    """(n, len(groups)) m: the least distance between the arm's geoms off the mount and
    each named group's obstacles (negative: penetration), capped at ``reach``."""
    arm = [model.geom(ARM_GEOMS[link]).id for link in REFERENCE_LINKS]
    obstacles = [[model.geom(name).id for name in OBSTACLE_GROUPS[g]] for g in groups]
    data = mujoco.MjData(model)
    fromto = np.zeros(6)
    out = np.empty((len(configs), len(groups)))
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for k, geoms in enumerate(obstacles):
            out[i, k] = min(mujoco.mj_geomDistance(model, data, a, g, reach, fromto) for a in arm for g in geoms)
    return out


def thinner(model: mujoco.MjModel, by: float = 0.01) -> mujoco.MjModel:
    """A copy with every obstacle's radius ``by`` (m) smaller."""
    out = copy.copy(model)
    for names in OBSTACLE_GROUPS.values():
        for name in names:
            out.geom_size[out.geom(name).id, 0] -= by
    return out


def without(model: mujoco.MjModel, group: str) -> mujoco.MjModel:
    """A copy in which the group's obstacles collide with nothing."""
    out = copy.copy(model)
    for name in OBSTACLE_GROUPS[group]:
        g = out.geom(name).id
        out.geom_contype[g] = out.geom_conaffinity[g] = 0
    return out


@pytest.fixture(scope="module")
def solids():
    # grow=False: refining only the cells the surface crosses halves the cost; the grid
    # only has to be right outside DOUBT..SURE, and was so measured with it.
    return [SolidGrid(load_stl(os.path.join(MESH_DIR, name)), grow=False) for name in MESHES]


@pytest.fixture(scope="module")
def model():
    return baxter_reach.load_model("authors")


@pytest.fixture(scope="module")
def samples(model, solids):
    """{sample: (configs (n, 7), reference verdict (n,))}: the URDF's cylinders against
    the meshes."""
    configs = {"task": task_configs(model, N_TASK, seed=0),
               "raised": task_configs(model, N_RAISED, seed=1, raised=True)}
    return {name: (q, reference_verdict(q, solids)) for name, q in configs.items()}


@pytest.fixture(scope="module")
def verdicts(model, samples):
    """{sample: (n,) our verdict}: C MuJoCo on the MJCF."""
    return {name: model_verdict(model, q) for name, (q, _) in samples.items()}


@pytest.fixture(scope="module")
def capsule_verdicts(samples, solids):
    """{sample: (n,) verdict of our arm capsules against the meshes}."""
    return {name: reference_verdict(q, solids, "capsules") for name, (q, _) in samples.items()}


# --------------------------------------------------------------------------------------
# The tools
# --------------------------------------------------------------------------------------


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


def test_cylinder_surface_samples():
    """Samples lie on the closed cylinder's side or flat ends and cover it at about the spacing."""
    r, h = 0.06, 0.1
    p = cylinder_surface(r, h)
    rho = np.linalg.norm(p[:, :2], axis=1)
    on_side = np.isclose(rho, r, atol=1e-12) & (np.abs(p[:, 2]) <= h + 1e-12)
    on_end = np.isclose(np.abs(p[:, 2]), h, atol=1e-12) & (rho <= r + 1e-12)
    assert np.all(on_side | on_end)
    rng = np.random.default_rng(0)
    fine = cylinder_surface(r, h, spacing=0.002)
    probe = fine[rng.choice(len(fine), 500)]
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
    # the grid places the surface to within half a fine cell (0.0125 m here); the exact
    # test places it to the millimetre
    probe = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [0.3, 0.6, 0.98], [0.3, 0.6, 1.02], [0.02, 0.5, 0.5],
                      [-0.02, 0.5, 0.5], [0.3, 0.6, 0.999], [0.3, 0.6, 1.001]])
    grid = SolidGrid(cube_mesh(2), coarse=0.05)
    assert grid.inside(probe[:6]).tolist() == [True, False, True, False, True, False]
    assert grid.exact_inside(probe).tolist() == [True, False, True, False, True, False, True, False]
    assert grid.refined_nodes > 0


# --------------------------------------------------------------------------------------
# The arm
# --------------------------------------------------------------------------------------


def test_arm_capsules_lie_on_the_urdf_cylinders(model):
    """Each arm capsule of the MJCF lies on its URDF cylinder's axis with its radius and
    ends where CAPSULE_ENDS puts it, and at random 7-joint poses C MuJoCo puts its centre
    and axis where the numpy URDF chain puts that capsule's."""
    assert sorted(ARM_GEOMS.values()) == sorted(
        model.geom(g).name for g in range(model.ngeom) if model.geom(g).name.startswith(baxter_reach.ARM_GEOM_PREFIX))
    for link, geom in ARM_GEOMS.items():
        g = model.geom(geom).id
        radius, half, _ = capsule_on_cylinder(link)
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE, geom
        np.testing.assert_allclose(model.geom_size[g, :2], [radius, half], atol=1e-9, err_msg=geom)
    rng = np.random.default_rng(3)
    configs = np.vstack([np.zeros(7), rng.uniform(model.jnt_range[:7, 0], model.jnt_range[:7, 1], (5, 7))])
    axes = baxter_urdf.cylinder_axes(configs, ARM_GEOMS)
    data = mujoco.MjData(model)
    base = model.body("base").id
    for i, q in enumerate(configs):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        to_torso = data.xmat[base].reshape(3, 3)
        for link, geom in ARM_GEOMS.items():
            g = model.geom(geom).id
            centre, axis = axes[link]
            shift = capsule_on_cylinder(link)[2] - baxter_urdf.CYLINDERS[link][2]
            np.testing.assert_allclose((data.geom_xpos[g] - data.xpos[base]) @ to_torso, centre[i] + shift * axis[i],
                                       atol=1e-9, err_msg=geom)
            capsule_axis = to_torso.T @ data.geom_xmat[g].reshape(3, 3)[:, 2]
            assert abs(capsule_axis @ axis[i]) > 1 - 1e-12, geom


def test_the_arm_capsules_match_the_urdf_cylinders(samples, capsule_verdicts, capsys):
    """Our arm capsules against the meshes agree with the URDF's cylinders against them,
    within the checks' limits, on both samples: the arm alone."""
    figs = {name: figures(capsule_verdicts[name], ref) for name, (_, ref) in samples.items()}
    with capsys.disabled():
        for name, fig in figs.items():
            print(f"\narm capsules vs URDF cylinders, both against the meshes, {name}: {describe(fig)}", end="")
        print()
    assert not failed_checks(figs), {k: describe(f) for k, f in figs.items()}


# --------------------------------------------------------------------------------------
# The obstacles
# --------------------------------------------------------------------------------------


def test_obstacle_groups_cover_the_obstacles(model):
    """OBSTACLE_GROUPS names each obstacle of the authors' collision set once."""
    arm_type = model.geom_contype[model.geom("r_wrist").id]
    obstacles = [model.geom(g).name for g in range(model.ngeom) if model.geom_conaffinity[g] & arm_type]
    named = [n for names in OBSTACLE_GROUPS.values() for n in names]
    assert sorted(obstacles) == sorted(named)


def test_obstacles_match_the_meshes(verdicts, capsule_verdicts, capsys):
    """With the arm shaped as our capsules on both sides, our obstacles agree with the
    meshes within the checks' limits on both samples: the obstacles alone."""
    figs = {name: figures(verdicts[name], capsule_verdicts[name]) for name in verdicts}
    with capsys.disabled():
        for name, fig in figs.items():
            print(f"\nobstacles vs meshes, the arm as our capsules, {name}: {describe(fig)}", end="")
        print()
    assert not failed_checks(figs), {k: describe(f) for k, f in figs.items()}


def test_wrong_models_fail(model, samples, verdicts, capsys):
    """Every obstacle 1 cm thinner, and the model without any one group the task's
    verdict depends on, each fail a check that the model itself passes."""
    def run(m):
        figs = {name: figures(model_verdict(m, q), ref) for name, (q, ref) in samples.items()}
        return figs, failed_checks(figs)

    def show(figs):
        return "; ".join(f"{s} {f['recall']:.3f}/{f['precision']:.3f}/{f['agreement']:.4f}" for s, f in figs.items())

    model_figs = {name: figures(verdicts[name], ref) for name, (_, ref) in samples.items()}
    model_fails = failed_checks(model_figs)
    mutants = {"1 cm thinner": thinner(model)}
    mutants.update({f"without {g}": without(model, g) for g in OBSTACLE_GROUPS})
    caught = {}
    with capsys.disabled():
        print(f"\nrecall/precision/agreement, model: {show(model_figs)}; fails {sorted(model_fails)}")
        for name, mutant in mutants.items():
            figs, fails = run(mutant)
            caught[name] = sorted(fails - model_fails)
            print(f"  {name}: {show(figs)}; fails {caught[name] or 'nothing more'}")
    must_fail = ["1 cm thinner"] + [f"without {g}" for g in TASK_GROUPS]
    assert all(caught[name] for name in must_fail), caught


def test_the_task_cannot_tell_the_other_groups(model, samples, capsys):
    """Why no task pose can catch a wrong back, ridge, neck, post, plate or feet.

    At every task pose within NEAR of the back or ridge, the arm is in the meshes already
    (it gets there only through the shoulder block), so their verdict is "collision"
    whatever the back and ridge are. The task's poses keep 2 cm clear of the neck and
    post. And no pose within the joint limits (20,000 uniform 7-joint poses) brings the
    arm within 5 cm of the pedestal's plate or feet."""
    configs = np.vstack([samples["task"][0], samples["raised"][0]])
    ref = np.concatenate([samples["task"][1], samples["raised"][1]])
    task = group_distances(model, configs, BEHIND_SHOULDERS + CLEAR_OF_TASK)
    near = np.any(task[:, :len(BEHIND_SHOULDERS)] < NEAR, axis=1)
    clear = task[:, len(BEHIND_SHOULDERS):].min(axis=0)
    rng = np.random.default_rng(4)
    any_pose = rng.uniform(model.jnt_range[:7, 0], model.jnt_range[:7, 1], (20000, 7))
    reach = group_distances(model, any_pose, UNREACHABLE).min(axis=0)
    with capsys.disabled():
        print(f"\ntask poses near the back or ridge: {near.sum()}, of them in the meshes: {ref[near].sum()}; "
              f"least distance to the neck {clear[0]:.3f} m, post {clear[1]:.3f} m; any pose: to the plate "
              f"{reach[0]:.3f} m, feet {reach[1]:.3f} m")
    assert near.sum() >= 50 and ref[near].all()
    assert np.all(clear > 0.02), clear
    assert np.all(reach > 0.05), reach


# --------------------------------------------------------------------------------------
# The whole model
# --------------------------------------------------------------------------------------


def test_the_model_matches_rethinks_collision_model(samples, verdicts, capsys):
    """Over the task's poses our verdict finds >= 95% of the reference's collisions,
    >= 95% of ours are the reference's too, and the two agree on >= 98.5% of poses."""
    fig = figures(verdicts["task"], samples["task"][1])
    with capsys.disabled():
        print(f"\nmodel vs Rethink's collision model, task poses: {describe(fig)}")
    assert 0.05 < fig["reference"] / fig["n"] < 0.5, describe(fig)  # the test sees contacts at all
    assert not failed_checks({"task": fig}), describe(fig)


def test_the_model_matches_rethinks_collision_model_with_the_shoulder_raised(samples, verdicts, capsys):
    """With the shoulder raised (j2 < -1.5), where the arm passes the head, recall and
    precision are >= 0.9 each."""
    fig = figures(verdicts["raised"], samples["raised"][1])
    with capsys.disabled():
        print(f"\nmodel vs Rethink's collision model, raised-shoulder poses: {describe(fig)}")
    assert fig["reference"] >= 50, describe(fig)  # enough collisions to bound
    assert not failed_checks({"raised": fig}), describe(fig)

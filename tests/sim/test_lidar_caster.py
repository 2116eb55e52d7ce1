"""The 2D wall caster against PyBullet's ray test, and the lidar's choice of caster (SPEC 11)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
from scipy.ndimage import distance_transform_edt

from walker.core.config import LidarConfig
from walker.core.messages import Pose2D
from walker.errors import ConfigError
from walker.sim.engine import SimEngine
from walker.sim.lidar_caster import WallCaster
from walker.sim.sensors import SensorConfig
from walker.sim.world import GROUP_WALL, MASK_WALL, RAY_MASK_WALLS, SimWorld
from walker.world.maps import load_map, shipped_map, shipped_map_names

LIDAR = LidarConfig()
EXACT = SensorConfig(lidar=LidarConfig(noise_std_m=0.0))
LIDAR_HEIGHT_M = 0.30  # `RollatorParams.lidar_height_m`


def fan(lidar: LidarConfig = LIDAR) -> np.ndarray:
    """Unit beam directions in the lidar frame, shape (n, 3), as `PlanarLidar` casts them."""
    a = lidar.angle_min_rad + lidar.angle_increment_rad * np.arange(lidar.n_beams)
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)


def bullet_distances(cid: int, origin: np.ndarray, dirs: np.ndarray, range_m: float):
    """What `PlanarLidar` gets from `rayTestBatch`: distance per ray, inf where none."""
    hits = p.rayTestBatch(np.tile(origin, (len(dirs), 1)), origin + range_m * dirs,
                          numThreads=1, collisionFilterMask=RAY_MASK_WALLS, physicsClientId=cid)
    return np.array([h[2] * range_m if h[0] >= 0 else np.inf for h in hits])


def assert_same_hits(ours: np.ndarray, bullet: np.ndarray, tol_m: float = 1e-3) -> float:
    np.testing.assert_array_equal(np.isinf(ours), np.isinf(bullet))
    hit = np.isfinite(bullet)
    err = float(np.max(np.abs(ours[hit] - bullet[hit]), initial=0.0))
    assert err <= tol_m
    return err


def random_lidar_poses(occ_map, rng: np.random.Generator, n: int, max_tilt_rad: float):
    """(origin (3,), rotation (3, 3)) at free cells 0.3 m or more from any wall or unknown
    cell, any yaw, roll and pitch up to `max_tilt_rad`, height near the lidar's."""
    clearance = distance_transform_edt(occ_map.free) * occ_map.resolution_m
    rows, cols = np.nonzero(clearance >= 0.3)
    picks = rng.choice(len(rows), size=n, replace=False)
    xs, ys = occ_map.cell_to_world(rows[picks], cols[picks])
    for x, y in zip(np.atleast_1d(xs), np.atleast_1d(ys), strict=True):
        roll, pitch = rng.uniform(-max_tilt_rad, max_tilt_rad, 2)
        orn = p.getQuaternionFromEuler((roll, pitch, rng.uniform(-math.pi, math.pi)))
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        z = LIDAR_HEIGHT_M + rng.uniform(-0.02, 0.02)
        yield np.array([x + rng.uniform(-0.02, 0.02), y + rng.uniform(-0.02, 0.02), z]), rot


def test_distances_by_hand():
    # One box x in [1, 2], y in [-1, 1], 1 m high, in a frame turned by 0.3 rad about (5, -2).
    yaw = 0.3
    caster = WallCaster([[1.0, -1.0, 2.0, 1.0]], Pose2D(5.0, -2.0, yaw), (0.0, 1.0))
    c, s = math.cos(yaw), math.sin(yaw)
    origin = np.array([5.0, -2.0, 0.5])

    def world(dx, dy, dz=0.0):
        return (c * dx - s * dy, s * dx + c * dy, dz)

    up = math.radians(45.0)
    dirs = np.array([  # a fan: azimuths increase
        world(math.cos(-0.5), math.sin(-0.5)),  # face x = 1 at y = -tan 0.5: 1 / cos 0.5
        world(1.0, 0.0),  # straight at the face: 1 m
        # Climbing at 45 degrees: z = 1.52 at the face, over it.
        world(math.cos(up) * math.cos(0.2), math.cos(up) * math.sin(0.2), math.sin(up)),
        world(math.cos(0.5), math.sin(0.5)),
        world(math.cos(2.5), math.sin(2.5)),  # away from the box
    ])
    out = caster.cast(origin, dirs, 20.0)
    expected = [1 / math.cos(0.5), 1.0, math.inf, 1 / math.cos(0.5), math.inf]
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    # The same rays cut short by the range: the face at 1 m is out of a 0.9 m range.
    assert np.all(np.isinf(caster.cast(origin, dirs, 0.9)))
    # From above the box, sinking onto its top face at z = 1: (1.5, 0) is 1.5 m ahead.
    high = np.array([5.0, -2.0, 2.5])
    down = np.array([world(math.cos(-math.atan2(1.5, 1.5)), 0.0, math.sin(-math.atan2(1.5, 1.5)))])
    np.testing.assert_allclose(caster.cast(high, down, 20.0), [1.5 * math.sqrt(2)], atol=1e-12)


def test_unsuitable_fans_are_declined():
    caster = WallCaster([[1.0, -1.0, 2.0, 1.0]], Pose2D(0.0, 0.0, 0.0), (0.0, 1.0))
    straight_up = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    assert caster.cast(np.zeros(3), straight_up, 20.0) is None
    backwards = fan()[::-1]
    assert caster.cast(np.zeros(3), backwards, 20.0) is None


@pytest.mark.parametrize("name", shipped_map_names())
def test_matches_ray_test_batch_on_shipped_maps(name):
    occ_map = load_map(shipped_map(name))
    rng = np.random.default_rng(sum(map(ord, name)))
    with SimEngine() as engine:
        world = SimWorld(engine, occ_map)
        cid = engine.client_id
        casters = (WallCaster.from_world(world),)
        # Level scans, and scans tilted enough that beams pass over the walls and under them
        # (the floor does not stop a lidar ray).
        for max_tilt in (0.0, math.radians(3.0)):
            for origin, rot in random_lidar_poses(occ_map, rng, 12, max_tilt):
                dirs = fan() @ rot.T
                bullet = bullet_distances(cid, origin, dirs, LIDAR.range_max_m)
                for caster in casters:
                    ours = caster.cast(origin, dirs, LIDAR.range_max_m)
                    assert ours is not None
                    assert_same_hits(ours, bullet)


def test_lidar_default_is_the_wall_caster_with_the_same_scan_and_noise(sim):
    occ_map = load_map(shipped_map("t_junction"))
    pose = Pose2D(0.0, -3.0, 1.2)
    scans = {}
    for caster in ("auto", "bullet"):
        with sim(occ_map, pose, rng=np.random.default_rng(7)) as robot:
            robot.lidar.caster = caster  # type: ignore[assignment]
            scans[caster] = [robot.read_scan().ranges for _ in range(3)]
            scans[caster + " source"] = robot.lidar.last_source
    assert scans["auto source"] == "walls"
    assert scans["bullet source"] == "bullet"
    for ours, bullet in zip(scans["auto"], scans["bullet"], strict=True):
        # Noise drawn identically: differences are the casters' only (well under 1 mm).
        assert_same_hits(ours, bullet)


def test_lidar_falls_back_to_bullet_for_a_body_it_does_not_know(sim, make_box_map):
    with sim(make_box_map(), Pose2D(0.0, 0.0, 0.0), sensors=EXACT) as robot:
        cid = robot.engine.client_id
        free = robot.read_scan().ranges[540]  # straight ahead: the border, 5.6 m away
        assert robot.lidar.last_source == "walls"
        assert free > 4.0
        shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=0.2, height=1.0,
                                       physicsClientId=cid)
        lidar = robot.lidar_pose()
        post = p.createMultiBody(0.0, shape, -1, (lidar.x_m + 2.2, lidar.y_m, 0.5),
                                 physicsClientId=cid)
        p.setCollisionFilterGroupMask(post, -1, GROUP_WALL, MASK_WALL, physicsClientId=cid)
        ahead = robot.read_scan().ranges[540]
        assert robot.lidar.last_source == "bullet"
        assert ahead == pytest.approx(2.0, abs=1e-2)
        robot.lidar.caster = "walls"  # forced: the post is not seen
        assert robot.read_scan().ranges[540] == pytest.approx(free, abs=1e-9)
        robot.lidar.caster = "auto"
        p.removeBody(post, physicsClientId=cid)
        assert robot.read_scan().ranges[540] == pytest.approx(free, abs=1e-9)
        assert robot.lidar.last_source == "walls"


def test_unknown_caster_is_refused(sim):
    with sim() as robot, pytest.raises(ConfigError, match="caster"):
        robot.lidar.caster = "raytrace"  # type: ignore[assignment]


def test_lidar_with_given_walls_checks_the_bodies_itself(sim, make_box_map):
    from walker.sim.sensors import PlanarLidar

    with sim(make_box_map(), Pose2D(0.0, 0.0, 0.0), sensors=EXACT) as robot:
        cid = robot.engine.client_id
        link = next(j for j in range(p.getNumJoints(robot.body_id, physicsClientId=cid))
                    if p.getJointInfo(robot.body_id, j, physicsClientId=cid)[12] == b"lidar_link")
        lidar = PlanarLidar(cid, robot.body_id, link, EXACT.lidar, 1, None,
                            walls=WallCaster.from_world(robot.world))
        np.testing.assert_array_equal(lidar.read(0.0).ranges, robot.read_scan().ranges)
        assert lidar.last_source == "walls"
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=(0.1, 0.1, 0.5),
                                       physicsClientId=cid)
        p.createMultiBody(0.0, shape, -1, (3.0, 0.0, 0.5), physicsClientId=cid)
        lidar.read(0.0)
        assert lidar.last_source == "bullet"

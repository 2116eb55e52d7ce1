"""People and boxes that appear (SPEC 15): the social-force model against hand-computed forces,
determinism by seed, the lidar's caster against PyBullet's ray test with people around, person
contacts, the scenario schema, and a real run where the rollator stops for a person and walks
on."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
import pytest

from walker.core.messages import Pose2D
from walker.errors import ScenarioError
from walker.sim import metrics
from walker.sim.battery import summarise
from walker.sim.engine import SimEngine
from walker.sim.env import SimEnv
from walker.sim.harness import SimRun
from walker.sim.lidar_caster import Prisms, WallCaster, cast_prisms
from walker.sim.people import (
    PERSON_HEIGHT_M,
    PERSON_RADIUS_M,
    PERSON_SIDES,
    RobotShape,
    SimPeople,
    SocialForceParams,
    WallSet,
    social_accelerations,
)
from walker.sim.rollator import SimRollator
from walker.sim.rollator_params import RollatorParams
from walker.sim.scenario import (
    CrowdSpec,
    ForceSegment,
    ObstacleSpec,
    PersonSpec,
    Region,
    UserSpec,
    find_scenario,
    load_scenario_file,
)
from walker.sim.world import RAY_MASK_LIDAR, SimWorld, box_frame
from walker.world.maps import load_map, shipped_map

PRM = SocialForceParams()
R = PERSON_RADIUS_M
A, B = PRM.wall_a_mps2, PRM.wall_b_m  # 25 m/s^2, 0.08 m
V0, SIGMA = PRM.people_v0_m2ps2, PRM.people_sigma_m  # 2.1 m^2/s^2, 0.3 m


def accel(pos, vel=None, e=None, v0=None, **kw):
    pos = np.asarray(pos, dtype=float).reshape(-1, 2)
    n = len(pos)
    vel = np.zeros((n, 2)) if vel is None else np.asarray(vel, dtype=float)
    e = np.zeros((n, 2)) if e is None else np.asarray(e, dtype=float)
    v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=float)
    return social_accelerations(pos, vel, e, v0, PRM, **kw)


# -- the model, by hand -----------------------------------------------------------------------

def test_driving_term_relaxes_towards_the_desired_velocity():
    # (v0 e - v) / tau: from rest, 1.2 m/s along +x in tau = 0.5 s.
    np.testing.assert_allclose(accel([[0, 0]], e=[[1, 0]], v0=[1.2]), [[2.4, 0.0]])
    np.testing.assert_allclose(accel([[0, 0]], vel=[[1.0, 0.5]], e=[[1, 0]], v0=[1.0]),
                               [[0.0, -1.0]])


def test_two_people_standing_one_metre_apart():
    # Static: b = |r| = 1 m, f = V0 / sigma exp(-1 / sigma) = 7 exp(-10/3) along r.
    f = V0 / SIGMA * math.exp(-1.0 / SIGMA)
    a = accel([[0, 0], [1, 0]], e=[[1, 0], [0, 0]])
    # The first faces the second: full weight, and half of the opposing push turns it to its
    # right (-y); the second stands (no direction): full weight, no turn.
    np.testing.assert_allclose(a, [[-f, -PRM.pass_right_gain * f], [f, 0.0]], atol=1e-12)
    # Facing away, the other is behind (beyond 100 degrees): weight c = 0.5, no turn.
    a = accel([[0, 0], [1, 0]], e=[[-1, 0], [0, 0]])
    np.testing.assert_allclose(a[0], [-PRM.behind_weight * f, 0.0], atol=1e-12)


def test_ellipse_of_a_walking_neighbour():
    # b walks towards a at 1 m/s: dt = 2 s ahead it is 1 m closer. With a at (2, 0), b at
    # (0, 0), s = (2, 0): |r| = 2, |r - s| = 0, 2b = sqrt(2^2 - 2^2) = 0: the ellipse has
    # collapsed onto a; offset a sideways and compare the gradient with finite differences.
    pos = np.array([[2.0, 0.3], [0.0, 0.0]])
    vel = np.array([[0.0, 0.0], [1.0, 0.0]])

    def b_of(p_a):
        r = p_a - pos[1]
        s = vel[1] * PRM.anticipation_s
        return 0.5 * math.sqrt((np.hypot(*r) + np.hypot(*(r - s))) ** 2 - np.hypot(*s) ** 2)

    b = b_of(pos[0])
    h = 1e-6
    grad = np.array([(b_of(pos[0] + [h, 0]) - b_of(pos[0] - [h, 0])) / (2 * h),
                     (b_of(pos[0] + [0, h]) - b_of(pos[0] - [0, h])) / (2 * h)])
    a = accel(pos, vel=vel)
    np.testing.assert_allclose(a[0], V0 / SIGMA * math.exp(-b / SIGMA) * grad, rtol=1e-6)
    # Walking at it makes the push stronger than standing would.
    assert np.hypot(*a[0]) > np.hypot(*accel(pos)[0])


def test_wall_and_contact_forces():
    walls = [WallSet(Pose2D(0.0, 0.0, 0.0), np.array([[1.0, -5.0, 2.0, 5.0]]))]
    # 0.5 m from the face x = 1, facing it: A exp((r - d) / B), full weight; half of it
    # (opposing the walk) also turns the walker right.
    f = A * math.exp((R - 0.5) / B)
    np.testing.assert_allclose(accel([[0.5, 0.0]], e=[[1, 0]], walls=walls),
                               [[-f, -PRM.pass_right_gain * f]], rtol=1e-12)
    # Overlapping the wall by 0.03 m: body contact k * 0.03 on top, standing (no turn).
    d = R - 0.03
    a = accel([[1.0 - d, 0.0]], walls=walls)
    np.testing.assert_allclose(a, [[-(A * math.exp(0.03 / B) + PRM.contact_stiffness_ps2 * 0.03),
                                    0.0]], rtol=1e-12)
    # A wall rotated with its frame acts the same.
    yaw = 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    rot = [WallSet(Pose2D(0.0, 0.0, yaw), np.array([[1.0, -5.0, 2.0, 5.0]]))]
    a = accel([[0.5 * c, 0.5 * s]], walls=rot)
    np.testing.assert_allclose(a[0], -A * math.exp((R - 0.5) / B) * np.array([c, s]),
                               rtol=1e-12)


def test_the_rollator_repels_as_a_wall_and_as_a_walker():
    shape = RobotShape(-0.63, 0.72, 0.28).at(Pose2D(0.0, 0.0, 0.0), 0.0)
    # A person standing 0.5 m ahead of its front (x = 0.72): both terms along +x.
    d = 0.5
    a = accel([[0.72 + d, 0.0]], robot=shape)
    np.testing.assert_allclose(a, [[A * math.exp((R - d) / B) + V0 / SIGMA * math.exp(-d / SIGMA),
                                    0.0]], rtol=1e-12)
    # Rolling towards someone a little off its axis at 0.5 m/s, it pushes them aside harder
    # (on the axis itself the ellipse's gradient has no side to push to).
    moving = shape.at(Pose2D(0.0, 0.0, 0.0), 0.5)
    aside = [[0.72 + d, 0.4]]  # beside the front corner (0.72, 0.28)
    assert accel(aside, robot=moving)[0, 1] > 2 * accel(aside, robot=shape)[0, 1] > 0
    # The outline holds the user behind the grips: a person 0.5 m behind them is 0.13 m from it.
    rear = RobotShape.of(RollatorParams())
    assert rear.x_min_m == pytest.approx(-0.13 - 0.5)


def test_group_members_keep_together():
    pos = [[0.0, 0.0], [3.0, 0.0]]
    grouped = accel(pos, group=np.array([0, 0]))
    alone = accel(pos)
    # Two members: threshold (N - 1) / 2 = 0.5 m; 2.5 m beyond it at 1 m/s^2 per m.
    np.testing.assert_allclose(grouped - alone, [[2.5, 0.0], [-2.5, 0.0]], atol=1e-12)


# -- bodies, determinism ------------------------------------------------------------------------

def hall_people(n=8, seed=0, offset=0, people=()):
    sc = find_scenario("hall-people")
    crowd = dataclasses.replace(sc.crowd[0], n=n, seed_offset=offset)
    return dataclasses.replace(sc, crowd=(crowd,), people=tuple(people))


def crowd_starts(sc, seed):
    env = SimEnv(sc)
    try:
        env.reset(seed)
        return env.people.positions.copy(), env
    finally:
        env.close()


def test_crowds_are_drawn_from_the_seed_and_leave_the_other_streams_alone():
    a, env_a = crowd_starts(hall_people(), 3)
    b, _ = crowd_starts(hall_people(), 3)
    c, _ = crowd_starts(hall_people(), 4)
    d, _ = crowd_starts(hall_people(offset=1), 3)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c) and not np.allclose(a, d)
    # Everyone stands clear of the walls, of each other and of the rollator's start.
    assert np.all(np.abs(a) <= 10.0 - R)
    gaps = np.hypot(*(a[:, None, :] - a[None, :, :]).transpose(2, 0, 1))
    assert gaps[~np.eye(len(a), dtype=bool)].min() >= 2 * R
    assert np.hypot(a[:, 0] + 7.0, a[:, 1]).min() > 2.0
    # The user's and the grip offsets' streams draw as without people.
    bare = SimEnv(dataclasses.replace(hall_people(), crowd=()))
    bare.reset(3)
    try:
        assert bare.user._tremor_phase == env_a.user._tremor_phase
        assert (bare._offset_rng.bit_generator.state == env_a._offset_rng.bit_generator.state)
    finally:
        bare.close()


def test_people_move_the_same_for_the_same_seed():
    def track(seed):
        sc = hall_people(n=5).with_duration(2.0)
        env = SimEnv(sc)
        env.reset(seed)
        for _ in range(240):
            env.step()
        out = env.people.positions.copy()
        env.close()
        return out

    np.testing.assert_array_equal(track(1), track(1))


# -- the lidar with people around -------------------------------------------------------------

def test_caster_equals_ray_test_with_people_around():
    """The lidar's caster (walls + prisms + an appeared box) against `rayTestBatch` on the
    bodies themselves, at random poses, level and tilted."""
    occ = load_map(shipped_map("open_hall"))
    rng = np.random.default_rng(7)
    with SimEngine() as engine:
        world = SimWorld(engine, occ)
        robot = SimRollator(engine, world, Pose2D(0.0, 0.0, 0.0))
        people = SimPeople(engine, world, robot.body_id, RobotShape.of(robot.params),
                           lambda: (Pose2D(0.0, 0.0, 0.0), 0.0),
                           crowds=[CrowdSpec(n=12, region=Region(-6, -6, 6, 6),
                                             clear_of_robot_m=0.5)],
                           rng=np.random.SeedSequence(5))
        robot.lidar.add_people(people)
        box = world.add_box((2.5, -1.0), (0.6, 0.4, 0.8), 0.4)
        robot.lidar.add_boxes(WallCaster([(0.0, 0.0, 0.6, 0.4)], box_frame((2.5, -1.0),
                                                                            (0.6, 0.4), 0.4),
                                         (0.0, 0.8), bodies=(box,)))
        engine.step(10)
        walls = robot.lidar._wall_caster()
        assert walls is not None  # every body is accounted for: the fast caster stays on
        worst, hits = 0.0, 0
        for k in range(40):
            x, y = rng.uniform(-5, 5, 2)
            tilt = rng.uniform(-0.08, 0.08, 2) if k % 2 else (0.0, 0.0)
            orn = p.getQuaternionFromEuler((*tilt, rng.uniform(-math.pi, math.pi)))
            rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            origin = np.array([x, y, 0.3])
            dirs = robot.lidar._dirs_local @ rot.T
            ours = walls.cast(origin, dirs, 20.0, prisms=people.prisms())
            for extra in robot.lidar._boxes:
                ours = np.minimum(ours, extra.cast(origin, dirs, 20.0))
            raw = p.rayTestBatch(np.tile(origin, (len(dirs), 1)), origin + 20.0 * dirs,
                                 numThreads=1, collisionFilterMask=RAY_MASK_LIDAR,
                                 physicsClientId=engine.client_id)
            bullet = np.array([h[2] * 20.0 if h[0] >= 0 else np.inf for h in raw])
            np.testing.assert_array_equal(np.isinf(ours), np.isinf(bullet))
            hit = np.isfinite(bullet)
            worst = max(worst, float(np.abs(ours[hit] - bullet[hit]).max()))
            hits += sum(1 for h in raw if h[0] in people.bodies)
        assert worst < 1e-3
        assert hits > 1000  # the people were in view
        scan = robot.read_scan()
        assert robot.lidar.last_source == "walls" and len(scan.ranges) == 1081
        # A body nobody accounts for sends the lidar to PyBullet.
        extra = p.createMultiBody(0, p.createCollisionShape(p.GEOM_SPHERE, radius=0.1),
                                  basePosition=(3, 3, 0.3), physicsClientId=engine.client_id)
        robot.read_scan()
        assert robot.lidar.last_source == "bullet"
        del extra


def test_prism_cast_from_inside_and_beside():
    pr = Prisms(np.array([[2.0, 0.0]]), R, PERSON_SIDES, (0.0, PERSON_HEIGHT_M))
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    # Vertices lie at the angles 2 pi k / sides: one points at the origin.
    d = cast_prisms(np.array([0.0, 0.0, 0.3]), dirs, 20.0, pr)
    assert d[0] == pytest.approx(2.0 - R)
    assert np.isinf(d[1]) and np.isinf(d[2])
    # Straight at a face (normals at odd multiples of pi / sides), the apothem from the axis.
    n = np.array([math.cos(31 * math.pi / PERSON_SIDES), math.sin(31 * math.pi / PERSON_SIDES)])
    face = cast_prisms(np.array([*(np.array([2.0, 0.0]) + 3.0 * n), 0.3]),
                       np.array([[-n[0], -n[1], 0.0]]), 20.0, pr)
    assert face[0] == pytest.approx(3.0 - R * math.cos(math.pi / PERSON_SIDES))
    # From inside: the face it leaves through (here a vertex), as Bullet's mesh does.
    d = cast_prisms(np.array([2.0, 0.0, 0.3]), dirs, 20.0, pr)
    assert d[1] == pytest.approx(R) and d[2] == pytest.approx(R)
    # Over its head: nothing.
    assert np.isinf(cast_prisms(np.array([0.0, 0.0, 1.9]), dirs, 20.0, pr)[0])


def test_a_box_appears_when_due_and_never_on_the_rollator():
    """`upcoming-obstacle`'s box appears at 6 s 4.1 m ahead of the standing lidar, which casts
    it on the fast caster; a box due on the rollator's own place waits for it to leave."""
    sc = find_scenario("upcoming-obstacle")
    on_robot = ObstacleSpec(at_s=0.1, center=(-5.7, 0.0), size=(0.4, 0.4))
    still = UserSpec(kind="script", script=(ForceSegment(0.0, 1.0, 0.0),))  # holds, no push
    env = SimEnv(dataclasses.replace(sc, obstacles=(*sc.obstacles, on_robot), user=still))
    env.reset(0)
    try:
        lidar = env.robot.lidar
        ahead = int(np.argmin(np.abs(lidar._angles)))
        while env.time_s < 5.9:
            env.step()
        assert not env.obstacles.appeared
        before = env.robot.read_scan().ranges[ahead]
        while env.time_s < 6.1:
            env.step()
        (t_s, spec, body), = env.obstacles.appeared  # the one due on the rollator waits
        assert t_s == pytest.approx(6.0, abs=1 / 240) and spec == sc.obstacles[0]
        assert body in env.robot.world.obstacle_ids
        scan = env.robot.read_scan()
        assert lidar.last_source == "walls"
        # The lidar, 0.4 m ahead of the axle at x = -6, and the box's face at x = -1.5.
        assert scan.ranges[ahead] == pytest.approx(4.1, abs=0.02) and before > 10.0
        assert env.robot.in_collision() is False
    finally:
        env.close()


# -- contacts and clearance -----------------------------------------------------------------------

def test_a_person_walking_into_the_rollator_is_a_person_collision():
    """A person who does not avoid (no repulsion) walks into a standing rollator: one person
    collision, counted apart from the walls, and a clearance at or below zero."""
    blind = dataclasses.replace(PRM, wall_a_mps2=0.0, people_v0_m2ps2=0.0,
                                contact_stiffness_ps2=0.0)
    with SimEngine() as engine:
        world = SimWorld(engine, load_map(shipped_map("open_hall")))
        robot = SimRollator(engine, world, Pose2D(0.0, 0.0, 0.0), motorised=True)
        engine.step(48)
        people = SimPeople(engine, world, robot.body_id, RobotShape.of(robot.params),
                           lambda: (robot.pose(), 0.0),
                           people=[PersonSpec(start=(0.3, 2.0), goal=(0.3, -2.0),
                                              speed_mps=1.0)],
                           params=blind)
        clearances = []
        for step in range(240 * 4):
            engine.step(1)
            if step % 2 == 0:  # 120 Hz, as often as the environment's 100 Hz
                people.check_contacts()
            if step % 12 == 0:
                clearances.append(people.min_clearance(robot.pose(), 1.0))
        assert people.collisions >= 1
        assert not robot.in_collision()
        assert min(clearances) <= 0.0
        # It walked on through (kinematic: the rollator does not stop it) and out again.
        assert people.positions[0, 1] < -1.0


def test_people_metrics_and_their_battery_row():
    t = np.arange(10) * 0.01
    trace = {"t": t, "user_force": np.array([0, 6, 6, 6, 0, 6, 6, 6, 6, 6], float),
             "v_true": np.zeros(10), "omega_true": np.array([0, 0, 0, 0, 0, 0, 0.2, 0, 0, 0])}
    clearance = {"t": t[:3], "clearance_m": np.array([0.4, 0.12, math.inf])}
    m = metrics.people_metrics(trace, clearance, people=2, person_collisions=1,
                               control_period_s=0.01)
    # Pushing and standing at 1-3 and 5, 7-9 (turning at 6): longest 3 samples, 7 in all.
    assert m.max_stuck_s == pytest.approx(0.03) and m.stuck_time_s == pytest.approx(0.07)
    assert m.min_person_clearance_m == 0.12 and m.person_near_misses == 1
    until = metrics.people_metrics(trace, None, people=0, person_collisions=0,
                                   control_period_s=0.01, until_s=0.025)
    assert until.max_stuck_s == pytest.approx(0.02)  # the exit was reached at 0.025 s
    assert until.to_json()["min_person_clearance_beyond_search"] is True
    outs = [{**m.to_json(), "scenario": "x", "seed": 0, "success": False, "failures": ["a"],
             "real_time_factor": None, "decision": None, "collisions": 0, "min_clearance_m": 1.0,
             "min_clearance_beyond_search": True, "clearance_search_m": 1.0, "near_misses": 0,
             "shield_interventions": 0, "blind_time_s": 0.0, "state_switches_per_min": 0.0,
             "override_time_s": 0.0, "max_speed_near_obstacle_mps": 0.0},
            {**until.to_json(), "scenario": "x", "seed": 1, "success": True, "failures": [],
             "real_time_factor": None, "decision": None, "collisions": 0, "min_clearance_m": 1.0,
             "min_clearance_beyond_search": True, "clearance_search_m": 1.0, "near_misses": 0,
             "shield_interventions": 0, "blind_time_s": 0.0, "state_switches_per_min": 0.0,
             "override_time_s": 0.0, "max_speed_near_obstacle_mps": 0.0}]
    row = summarise("x", outs).to_json()
    assert row["people"] == 2 and row["person_collisions"] == 1
    assert row["min_person_clearance_m"] == 0.12 and not row["min_person_clearance_beyond_search"]
    assert row["max_stuck_s"] == pytest.approx(0.03)


# -- the schema -----------------------------------------------------------------------------------

def write(tmp_path, body):
    path = tmp_path / "s.yaml"
    path.write_text("name: s\nmap: open_hall\nstart: [0.0, 0.0, 0.0]\n" + body)
    return path


@pytest.mark.parametrize("body, words", [
    ("people:\n  - {start: [2.0, 2.0]}\n", ["s.yaml", "people[0]", "goal"]),
    ("people:\n  - {start: [2.0, 2.0], goal: [3.0, 3.0], speed_mps: 9.0}\n",
     ["people[0]", "speed_mps"]),
    ("people:\n  - {start: [2.0, 2.0], goal: [3.0, 3.0], pace: 1.0}\n",
     ["people[0]", "unknown key 'pace'"]),
    ("people:\n  - {start: [2.0, 2.0], route: [[1.0, 1.0]], loop: true}\n", ["loop"]),
    ("crowd: {n: 0, region: {x_min: 0, y_min: 0, x_max: 1, y_max: 1}}\n", ["crowd[0]", "n"]),
    ("crowd: {n: 3}\n", ["crowd[0]", "region"]),
    ("obstacles:\n  - {at_s: 1.0, center: [1.0, 1.0], size: [0.5, 9.0]}\n",
     ["obstacles[0]", "size"]),
    ("success: {min_person_clearance_m: 0.3}\n", ["min_person_clearance_m", "people"]),
])
def test_schema_errors_name_the_file_and_the_key(tmp_path, body, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario_file(write(tmp_path, body))
    for w in words:
        assert w in str(err.value)


def test_people_inside_walls_or_on_the_rollator_are_refused(tmp_path):
    for start, words in (([10.0, 0.0], "wall"), ([0.3, 0.0], "rollator")):
        path = write(tmp_path, f"people:\n  - {{start: {start}, goal: [3.0, 3.0]}}\n")
        with pytest.raises(ScenarioError, match=words) as err:
            SimEnv(load_scenario_file(path)[0])
        assert "people[0]" in str(err.value)
    sc = load_scenario_file(write(tmp_path, "obstacles:\n  - {at_s: 2.0, center: [2, 0], "
                                            "size: [0.6, 0.6]}\n"))[0]
    assert sc.obstacles == (ObstacleSpec(2.0, (2.0, 0.0), (0.6, 0.6)),)
    assert sc.obstacles[0].extent_m == (0.6, 0.6, 0.8)


# -- a real run ---------------------------------------------------------------------------------

def test_rollator_stops_for_a_person_and_walks_on():
    """A person stands in a 2 m corridor: no way past, the controller goes idle and the
    rollator stops short of them; when they walk on (17 s), so does the rollator. No contact
    with anything, and the user is never held up longer than they waited for the person."""
    sc = find_scenario("person-waits-in-corridor").with_duration(22.0)
    result = SimRun(sc, seed=0).run()
    out = result.outcome
    tr = result.trace
    t, v = tr["t"], np.abs(tr["v_true"])
    assert out.collisions == 0 and out.people.person_collisions == 0
    assert "idle" in out.states_visited
    stood = (t > 5.0) & (t < 17.0) & (v < 0.05)
    assert stood.sum() * 0.01 > 1.0  # stopped for the person, a second or more
    before = t < 17.0  # and short of the person's body
    assert tr["x"][before].max() + 0.72 < 8.0 - PERSON_RADIUS_M
    after = t > 19.5
    assert v[after].mean() > 0.15 and tr["x"][-1] > 7.5  # then walked on
    assert out.people.min_person_clearance_m > 0.1
    assert 1.0 < out.people.max_stuck_s < 10.0
    d = result.to_json()
    assert d["people"] == 1 and d["person_collisions"] == 0
    assert result.people["xy"].shape[1:] == (1, 2)

"""The mission state machine against a scripted driver, perception and executive (no ROS).

The fake driver plans with the lead's planner and moves the robot along the path at 0.5 m/s;
the fake perception reports a face's reflector as a candidate when the robot is within the
sensing radius in front of it, and recognizes the object when the robot stands in front of that
face facing it (as the camera would read the code).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from subgoal_common.occupancy import MapGrid
from subgoal_common.protocol import DriverState, DriverStatus
from subgoal_common.scenario import load_scenario
from subgoal_common.world import World, occupancy_from_scenario
from subgoal_planner.exploration.approach import Candidate
from subgoal_planner.exploration.grid import KnownObject
from subgoal_planner.exploration.mission import Explorer, GoalCommand, GoalKind, MissionConfig, Phase, PointStatus

DT = 100_000_000  # tick: 0.1 s
SPEED = 0.5  # m/s


@dataclass
class Box:
    object_id: str
    pose: tuple[float, float, float]
    size: tuple[float, float]

    def faces(self) -> list[tuple[float, float, float]]:
        """(x, y, outward normal) of the four face centres."""
        x, y, th = self.pose
        out = []
        for k, half in enumerate((self.size[0] / 2, self.size[1] / 2, self.size[0] / 2, self.size[1] / 2)):
            n = th + k * math.pi / 2
            out.append((x + half * math.cos(n), y + half * math.sin(n), n))
        return out


@dataclass
class Sim:
    """Driver + perception + executive stand-ins around one Explorer."""

    explorer: Explorer
    boxes: list[Box]
    robot: np.ndarray
    planner_world: World
    now: int = 0
    path: list[np.ndarray] = field(default_factory=list)
    goal: GoalCommand | None = None
    recognized: dict[str, Box] = field(default_factory=dict)
    busy_ticks: int = 0
    busy_log: list[str] = field(default_factory=list)
    goals: list[GoalCommand] = field(default_factory=list)
    block: set[int] = field(default_factory=set)  # indices of goals (in order sent) the driver refuses
    distance: float = 0.0

    def status(self, state: DriverState, stamp: int) -> None:
        self.explorer.on_driver_status(DriverStatus(stamp, state, 0.0, ""), self.now)

    def step(self) -> None:
        self.now += DT
        cmd = self.explorer.tick(self.now)
        if cmd is not None:
            self.goals.append(cmd)
            if len(self.goals) - 1 in self.block:
                self.goal = None
                self.path = []
                self.status(DriverState.REFUSED, cmd.stamp_ns)
            else:
                if self.goal is not None:
                    self.status(DriverState.ABORTED, self.goal.stamp_ns)
                self.goal = cmd
                known = list(self.recognized.values())
                world = World(self.planner_world.grid, self.planner_world.occupied, self.planner_world.robot_radius,
                              [b.object_id for b in known], np.array([b.size for b in known]).reshape(-1, 2),
                              np.zeros((len(known), 3)))
                state = np.array([b.pose for b in known]).reshape(-1, 3)
                plan = world.plan_empty(self.robot, np.array(cmd.pose), state)
                assert plan.ok, (self.robot, cmd)
                self.path = _densify(plan.poses, SPEED * DT / 1e9)
                self.status(DriverState.ACTIVE, cmd.stamp_ns)
        if self.path:
            nxt = self.path.pop(0)
            self.distance += float(np.hypot(*(nxt[:2] - self.robot[:2])))
            self.robot = nxt
            if not self.path and self.goal is not None:
                self.robot = np.array(self.goal.pose)
                self.status(DriverState.REACHED, self.goal.stamp_ns)
                self.goal = None
        self.explorer.on_pose(float(self.robot[0]), float(self.robot[1]), float(self.robot[2]), self.now)
        self.perceive()
        if self.busy_ticks > 0:
            self.busy_ticks -= 1
            if self.busy_ticks == 0:
                self.explorer.on_executive("idle")

    def perceive(self) -> None:
        x, y, th = self.robot
        cands = []
        for box in self.boxes:
            if box.object_id in self.recognized:
                continue
            for fx, fy, n in box.faces():
                d = math.hypot(fx - x, fy - y)
                in_front = (x - fx) * math.cos(n) + (y - fy) * math.sin(n) > 0.05
                if d <= 0.8 and in_front:
                    cands.append(Candidate(fx, fy, n))
                facing = abs(math.remainder(math.atan2(fy - y, fx - x) - th, 2 * math.pi)) < math.radians(20)
                if d <= 0.9 and in_front and facing and self.goal is None:
                    self.recognized[box.object_id] = box
                    self.explorer.on_objects([KnownObject(b.object_id, b.pose, b.size)
                                              for b in self.recognized.values()], self.now)
                    self.explorer.on_executive("busy")
                    self.busy_log.append(box.object_id)
                    self.busy_ticks = 20
                    break
        self.explorer.on_candidates([c for c in cands if not any(
            _near_box(c, b) for b in self.recognized.values())])

    def run(self, max_ticks: int = 20_000) -> None:
        for _ in range(max_ticks):
            self.step()
            if self.explorer.phase is Phase.DONE and self.goal is None and self.busy_ticks == 0:
                return
        raise AssertionError(f"not done after {max_ticks} ticks: {self.explorer.state_dict()}")


def _near_box(c: Candidate, b: Box) -> bool:
    return any(math.hypot(c.x - fx, c.y - fy) < 0.05 for fx, fy, _ in b.faces())


def _densify(poses: np.ndarray, step: float) -> list[np.ndarray]:
    out = []
    for a, b in itertools.pairwise(poses):
        n = max(1, math.ceil(float(np.hypot(*(b[:2] - a[:2]))) / step))
        out += [np.array([*(a[:2] + (b[:2] - a[:2]) * k / n), b[2]]) for k in range(1, n + 1)]
    return out


def make_sim(boxes: list[Box], cfg: MissionConfig | None = None) -> Sim:
    scen = load_scenario("field3")
    grid = MapGrid(occupancy_from_scenario(scen), scen.cell)
    logs: list[str] = []
    ex = Explorer(cfg or MissionConfig(), log=logs.append)
    ex.set_map(grid)
    assert ex.planner is not None
    sim = Sim(ex, boxes, np.array(scen.robot_start), ex.planner.space.world)
    sim.logs = logs  # type: ignore[attr-defined]
    return sim


def test_empty_field_walks_the_tour_covers_everything_and_returns() -> None:
    sim = make_sim([])
    sim.run()
    ex = sim.explorer
    st = ex.state_dict()
    assert st["state"] == "done" and st["returned"] is True
    assert st["coverage"] == 1.0
    assert st["next"] == st["of"] == len(ex.points)
    assert ex.start is not None and ex.plan is not None
    assert np.hypot(*(sim.robot[:2] - np.array(ex.start[:2]))) < 1e-6
    assert all(p.status in (PointStatus.REACHED, PointStatus.COVERED) for p in ex.points)
    assert ex.approached == 0
    kinds = [g.kind for g in sim.goals]
    assert kinds[-1] is GoalKind.RETURN and GoalKind.APPROACH not in kinds
    # the points skipped as sensed on the way make the drive no longer than the plan
    assert sim.distance <= ex.plan.length + 0.05


def test_objects_interrupt_the_tour_which_resumes_and_all_are_found() -> None:
    boxes = [Box("A", (0.55, 1.6, math.pi / 2), (0.4, 0.3)), Box("B", (1.95, 1.2, math.pi), (0.4, 0.3)),
             Box("C", (1.45, 2.3, 0.0), (0.4, 0.3))]
    sim = make_sim(boxes)
    sim.run()
    ex = sim.explorer
    assert sorted(sim.recognized) == ["A", "B", "C"]
    assert sorted(sim.busy_log) == ["A", "B", "C"]
    assert ex.approached >= 3
    st = ex.state_dict()
    assert st["state"] == "done" and st["returned"] is True and st["coverage"] == 1.0
    kinds = [g.kind for g in sim.goals]
    # interrupted: approach goals between tour goals, and the tour went on after each
    first_approach = kinds.index(GoalKind.APPROACH)
    assert GoalKind.TOUR in kinds[first_approach:]
    assert kinds[-1] is GoalKind.RETURN


def test_no_goal_while_the_executive_is_busy_and_resume_after() -> None:
    sim = make_sim([])
    for _ in range(12):  # on the way to the first point
        sim.step()
    n_before = len(sim.goals)
    assert n_before == 1 and sim.path
    sim.explorer.on_executive("busy")
    sim.path, sim.goal = [], None  # the executive takes the driver over (and leaves the robot there)
    for _ in range(50):
        sim.step()
    assert sim.explorer.state_dict()["state"] == "waiting"
    assert len(sim.goals) == n_before  # nothing sent while busy
    sim.explorer.on_executive("idle")
    sim.step()
    assert len(sim.goals) == n_before + 1  # the interrupted goal, re-sent
    assert sim.goals[-1].pose == sim.goals[n_before - 1].pose
    sim.run()
    assert sim.explorer.state_dict()["returned"] is True


def test_refused_tour_points_are_skipped() -> None:
    sim = make_sim([])
    sim.block = {0, 1}
    sim.run()
    ex = sim.explorer
    skipped = [p for p in ex.points if p.status is PointStatus.SKIPPED]
    assert len(skipped) == 2 and "refused" in skipped[0].note
    assert ex.state_dict()["returned"] is True


def test_a_goal_without_any_status_is_resent() -> None:
    sim = make_sim([])
    sim.explorer.on_pose(0.4, 0.4, 0.0, 0)
    cmd = sim.explorer.tick(DT)
    assert cmd is not None
    assert sim.explorer.tick(2 * DT) is None
    again = sim.explorer.tick(DT + 6 * 1_000_000_000)
    assert again is not None and again.pose == cmd.pose and again.stamp_ns > cmd.stamp_ns


def test_foreign_active_goal_holds_and_old_own_status_is_ignored() -> None:
    sim = make_sim([])
    ex = sim.explorer
    ex.on_pose(0.4, 0.4, 0.0, 0)
    first = ex.tick(DT)
    assert first is not None
    ex.on_driver_status(DriverStatus(first.stamp_ns, DriverState.ACTIVE), 2 * DT)
    # someone else's goal takes over: the explorer holds instead of fighting
    ex.on_driver_status(DriverStatus(first.stamp_ns, DriverState.ABORTED, message="pre-empted"), 3 * DT)
    ex.on_driver_status(DriverStatus(123_456_789_000, DriverState.ACTIVE), 3 * DT)
    assert all(ex.tick(t * DT) is None for t in range(4, 40))
    ex.on_driver_status(DriverStatus(123_456_789_000, DriverState.REACHED), 40 * DT)
    again = ex.tick(41 * DT)
    assert again is not None and again.pose == first.pose


@pytest.mark.parametrize("state", ["busy", "unknown-state"])
def test_any_non_idle_executive_state_stops_the_explorer(state: str) -> None:
    sim = make_sim([])
    sim.explorer.on_executive(state)
    sim.explorer.on_pose(0.4, 0.4, 0.0, 0)
    assert sim.explorer.tick(DT) is None
    assert sim.explorer.state_dict()["state"] == "waiting"
    sim.explorer.on_executive("done")
    assert sim.explorer.tick(2 * DT) is not None


def test_a_stale_estimate_over_the_robot_does_not_wall_it_in() -> None:
    """A make demo run: C just set down at its goal, the robot at C's holding pose (1.0, 3.175), and
    perception's /objects still held C where the robot stands (seen while carried). Planning around
    that estimate left the robot no way out, A's reflector looked unreachable and was skipped for
    good. An estimate overlapping the robot is not planned around: the approach starts."""
    scen = load_scenario("field3")
    ex = Explorer(MissionConfig(), log=lambda _m: None)
    ex.set_map(MapGrid(occupancy_from_scenario(scen), scen.cell))
    ex.on_pose(0.4, 0.4, 0.0, 0)  # the start
    ex.on_pose(1.0, 3.175, 0.0, 1)
    stale = KnownObject("C", (0.997, 3.144, 0.016), (0.4, 0.3))
    placed = KnownObject("B", (1.951, 3.177, 0.02), (0.4, 0.3))
    ex.on_objects([placed, stale], 2)
    assert [o.object_id for o in ex.obstacles()] == ["B"]
    ex.on_candidates([Candidate(0.55, 1.80, math.pi / 2)])  # A's +y face
    ns = 1_000_000_000
    for k in range(50):
        ex.tick(10 * ns + k * ns // 10)
        if ex.task is not None:
            break
    assert ex.task is not None and ex.task.cand == Candidate(0.55, 1.80, math.pi / 2)
    assert ex.handled == []  # not skipped


def test_a_candidate_without_an_approach_pose_is_tried_again_when_the_way_opens() -> None:
    """The robot in the start corner, walled in by two recognized objects: A's reflector has no
    reachable approach pose. It is deferred, not given up: tried again when an object has moved (here
    a better estimate of Q opens the way) or the robot has; given up after `approach_attempts`."""
    scen = load_scenario("field3")
    logs: list[str] = []
    ex = Explorer(MissionConfig(), log=logs.append)
    ex.set_map(MapGrid(occupancy_from_scenario(scen), scen.cell))
    ex.on_pose(0.4, 0.4, 0.0, 0)
    p = KnownObject("P", (0.25, 0.8, 0.0), (0.5, 0.2))  # above the robot, from the left wall
    q = KnownObject("Q", (0.8, 0.3, 0.0), (0.2, 0.6))  # right of it, from the bottom wall
    cand = Candidate(0.55, 1.80, math.pi / 2)
    ns = 1_000_000_000
    clock = [1]

    def objects(*objs: KnownObject) -> None:
        clock[0] += ns
        ex.on_objects(list(objs), clock[0])

    def ticks() -> None:
        for _ in range(50):
            clock[0] += ns // 10
            ex.tick(clock[0])
            if ex.task is not None:
                return

    objects(p, q)
    ex.on_candidates([cand])
    ticks()
    assert ex.task is None and [(d.x, d.y, d.times) for d in ex.deferred] == [(0.55, 1.80, 1)]
    assert ex.handled == [] and any("tried again" in m for m in logs)
    ticks()  # nothing moved: not tried again
    assert ex.task is None and ex.deferred[0].times == 1
    objects(p, KnownObject("Q", (2.0, 0.3, 0.0), (0.2, 0.6)))  # Q stands elsewhere: the way is open
    ticks()
    assert ex.task is not None and ex.task.cand == cand and ex.deferred == []

    # still walled in however the estimates move: given up after approach_attempts (3) tries
    ex2 = Explorer(MissionConfig(), log=lambda _m: None)
    ex2.set_map(MapGrid(occupancy_from_scenario(scen), scen.cell))
    ex2.on_pose(0.4, 0.4, 0.0, 0)
    ex, logs[:] = ex2, []
    for k in range(3):
        objects(KnownObject("P", (0.25, 0.8 + 0.15 * (k % 2), 0.0), (0.5, 0.2)), q)
        ex.on_candidates([cand])
        ticks()
        assert ex.task is None
    assert ex.deferred == [] and ex.handled == [(0.55, 1.80)]


def test_a_restarted_explorer_goes_on_with_the_tour_from_its_state() -> None:
    """Issue 17: the explorer process dies half-way; a new one given the state the old one left
    (through JSON, as the state file holds it) keeps the start it returns to and skips what was
    sensed before, instead of touring the whole field again from where the robot stands."""
    import json

    from subgoal_common.statefile import StateError

    sim = make_sim([])
    while sim.explorer.coverage_fraction < 0.5:
        sim.step()
    assert sim.explorer.plan is not None and sim.explorer.start is not None
    full, start = sim.explorer.plan.length, sim.explorer.start
    before = sim.explorer.coverage_fraction
    assert before < 0.9 and sim.explorer.phase is Phase.EXPLORING
    state = json.loads(json.dumps(sim.explorer.snapshot()))
    scen = load_scenario("field3")
    logs: list[str] = []
    fresh = Explorer(MissionConfig(), log=logs.append)  # no start_pose parameter: the state has it
    fresh.restore(state)
    fresh.set_map(MapGrid(occupancy_from_scenario(scen), scen.cell))
    sim.explorer, sim.goal, sim.path = fresh, None, []  # the old goal died with the old process
    driven = sim.distance
    sim.run()
    assert fresh.start == start
    assert fresh.coverage_fraction == 1.0 and fresh.returned
    assert np.hypot(*(sim.robot[:2] - np.array(start[:2]))) < 1e-6
    assert sim.distance - driven < full - 2.0  # the part sensed before was not driven again
    assert any("restarted" in line for line in logs)
    with pytest.raises(StateError, match="covered"):
        Explorer(MissionConfig()).restore({**state, "covered": "all"})


def test_once_the_executive_moves_an_object_aside_exploration_looks_again_behind_it() -> None:
    # corridor4's corridor with D recognized at its mouth: the tour and its mop-ups end with the far
    # part not sensed from any reachable position. D moved out of the corridor (by the executive,
    # while the explorer waits), the explorer goes back to exploring and senses more of it
    scen = load_scenario("corridor4")
    grid = MapGrid(occupancy_from_scenario(scen), scen.cell)
    logs: list[str] = []
    ex = Explorer(MissionConfig(), log=logs.append)
    ex.set_map(grid)
    assert ex.planner is not None
    sim = Sim(ex, [], np.array(scen.robot_start), ex.planner.space.world)
    mouth = Box("D", (2.75, 2.275, 0.0), (0.4, 0.3))
    sim.recognized["D"] = mouth
    ex.on_objects([KnownObject("D", mouth.pose, mouth.size)], 0)
    sim.run()
    before = ex.coverage_fraction
    assert before < 0.99 and any("no reachable position senses them" in line for line in logs)
    ex.on_executive("busy")
    sim.step()
    aside = Box("D", (1.0, 0.6, 0.0), (0.4, 0.3))
    sim.recognized["D"] = aside
    ex.on_objects([KnownObject("D", aside.pose, aside.size)], sim.now)
    ex.on_executive("idle")
    sim.step()
    assert ex.phase is Phase.EXPLORING and any("looking again" in line for line in logs)
    sim.run()
    assert ex.coverage_fraction > before + 0.01
    assert ex.state_dict()["returned"] is True

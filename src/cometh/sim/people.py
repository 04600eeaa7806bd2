"""Who is in the room and where they go: statures, proportions and non-colliding paths.

:func:`draw_people` gives each person (own stream ``("person", i)``) a stature drawn
uniformly in ``[stature_min_m, stature_max_m]``, per-segment length factors (the
individual proportions, left and right alike), a girth factor, a preferred walking
speed and, with ``enter_prob`` / ``leave_prob``, a time to enter or leave by the door;
with ``body = "anthropometric"`` the stature and the proportions come instead from
:func:`cometh.sim.anthropometry.draw_anthropometry` (stream ``("person", i, "body")``).

:func:`plan_paths` moves everyone together at 50 Hz. A person alternates between
walking to a goal and staying at it (standing, working, turning on the spot). Walking
follows the social-force model (Helbing & Molnár 1995: relaxation to the desired
velocity, exponential repulsion from people and walls, a tangential term so people
pass on the right), with bounded acceleration, so paths are smooth. On top of that a
hard rule keeps every pair of pelvis centres at least ``min_separation_m`` apart at
every step: a step that would break it is shortened. Goals are chosen away from other
people, their goals and the paths of motion-capture clips (which are prescribed and do
not react). People entering start outside the door and walk in; people leaving walk
out and disappear; a person is *present* while inside the room.

Issue 16 (each off by default and drawn from streams of its own, ``("path", id,
"encounter")`` and ``("path", id, "absence")``, so scenes without them are unchanged):
after a stay a person may plan a close encounter with someone at rest
(:mod:`cometh.sim.encounters`; both then keep to straight lines and repel each other
only weakly), step out by the door and come back after an absence (``reenter_prob``),
or stay a while at a spot no camera sees (``offview_prob``,
:func:`cometh.sim.coverage.uncovered_spots`). ``twin_pairs`` makes person 2k+1 a near
copy of person 2k (stream ``("person", 2k+1, "twin")``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from cometh.errors import ConfigError
from cometh.sim.anthropometry import Anthropometry, draw_anthropometry
from cometh.sim.config import PeopleConfig, SimConfig
from cometh.sim.coverage import uncovered_spots
from cometh.sim.encounters import cross_goals, pass_goals, side_goals
from cometh.sim.processes import rng_for

__all__ = [
    "Activity",
    "DoorPoints",
    "Encounter",
    "PathSample",
    "PathTrack",
    "PersonSpec",
    "door_points",
    "draw_people",
    "plan_paths",
]

FloatArray = NDArray[np.float64]
PATH_DT_S = 0.02
"""Time step of the path simulation (s)."""

_SEGMENT_GROUPS = (
    "pelvis",
    "femur",
    "tibia",
    "talus",
    "calcaneus",
    "toes",
    "lumbar",
    "thorax",
    "head",
    "scapula",
    "humerus",
    "ulna",
    "radius",
    "hand",
)
_WAIT, _WALK, _STAY, _GONE = 0, 1, 2, 3
_TAU_S, _A_SOC, _B_SOC, _A_WALL, _B_WALL = 0.5, 2.0, 0.3, 3.0, 0.2  # social-force constants
_ACC_MAX, _YAW_RATE, _ARRIVE_M, _STUCK_S = 2.0, 2.5, 0.15, 3.0
_MEET_M, _TWIN_SD, _TWIN_MAX = 0.05, 0.002, 0.005  # side-by-side meeting; twins' deviation
_LOOKAHEAD_M = 0.8  # encounter walkers steer to their line this far ahead


@dataclass(frozen=True)
class PersonSpec:
    """One person.

    Attributes:
        id: persistent id (0-based, as in groundtruth.jsonl and labels.jsonl).
        stature_m: stature before per-segment factors (see :mod:`cometh.sim.motion`).
        segment_scales: per-segment length factors of the body model.
        build: girth factor of the body shape.
        speed_mps: preferred walking speed.
        enter_s: time of entering by the door, or ``None`` (in the room from the start).
        leave_s: earliest time of leaving by the door, or ``None``.
        motion_file: motion-capture clip driving this person, or ``None`` (procedural).
        anthropometry: the person's own skeleton, drawn independently of the body model
            (``population.body = "anthropometric"``), or ``None``: the model with
            ``segment_scales``.
        twin_of: the person whose body this one copies within 0.5 % (``twin_pairs``), or
            ``None``.
    """

    id: int
    stature_m: float
    segment_scales: dict[str, float]
    build: float
    speed_mps: float
    enter_s: float | None
    leave_s: float | None
    motion_file: str | None = None
    anthropometry: Anthropometry | None = None
    twin_of: int | None = None


def draw_people(config: SimConfig, seed: int) -> tuple[PersonSpec, ...]:
    """Draw the people of a scene (each from its own stream)."""
    pc, files = config.population, config.motion.files
    out: list[PersonSpec] = []
    for i in range(config.people):
        rng = rng_for(seed, "person", i)
        u = rng.random(6)
        z = rng.standard_normal(2 * len(_SEGMENT_GROUPS))
        scales = {}
        for g, name in enumerate(_SEGMENT_GROUPS):
            f = 1.0 + np.clip(
                pc.proportion_sd * z[2 * g], -3 * pc.proportion_sd, 3 * pc.proportion_sd
            )
            if name in ("pelvis", "lumbar", "thorax", "head"):
                scales[name] = round(float(f), 6)
            else:
                asym = 0.005 * np.clip(z[2 * g + 1], -2, 2)
                scales[f"{name}_l"] = round(float(f * (1 + asym)), 6)
                scales[f"{name}_r"] = round(float(f * (1 - asym)), 6)
        replay = config.motion.replay and files
        mocap = files[i % len(files)] if replay or i < len(files) else None
        body = None
        if pc.body == "anthropometric" and mocap is None:  # its own stream: the rest is as is
            body = draw_anthropometry(rng_for(seed, "person", i, "body"), pc.female_fraction,
                                      (pc.stature_min_m, pc.stature_max_m))  # fmt: skip
            scales = {}
        enter = leave = None
        if mocap is None and u[3] < pc.enter_prob:
            enter = float(u[4] * 0.5 * config.seconds)
        if mocap is None and u[5] < pc.leave_prob:
            start = enter or 0.0
            leave = float(start + 3.0 + (0.3 + 0.4 * u[4]) * max(0.0, config.seconds - start - 8))
        spec = PersonSpec(
            id=i,
            stature_m=body.stature_m
            if body is not None
            else float(pc.stature_min_m + (pc.stature_max_m - pc.stature_min_m) * u[0]),
            segment_scales=scales,
            build=float(pc.build_min + (pc.build_max - pc.build_min) * u[1]),
            speed_mps=float(pc.speed_min_mps + (pc.speed_max_mps - pc.speed_min_mps) * u[2]),
            enter_s=enter,
            leave_s=leave,
            motion_file=mocap,
            anthropometry=body,
        )
        if i % 2 == 1 and i // 2 < pc.twin_pairs and mocap is None and out[-1].motion_file is None:
            spec = _twin(spec, out[-1], rng_for(seed, "person", i, "twin"))
        out.append(spec)
    return tuple(out)


def _twin(spec: PersonSpec, of: PersonSpec, rng: np.random.Generator) -> PersonSpec:
    """``spec`` with ``of``'s sex, stature, proportions and build, each within 0.5 %
    (factors ``1 + 0.002 z``, z clipped to +-2.5); speed and timing stay ``spec``'s."""

    def near(value: float) -> float:
        z = float(np.clip(rng.standard_normal(), -_TWIN_MAX / _TWIN_SD, _TWIN_MAX / _TWIN_SD))
        return float(value * (1.0 + _TWIN_SD * z))

    body = None
    if of.anthropometry is not None:
        a = of.anthropometry
        lengths = {k: near(v) for k, v in sorted(a.lengths.items())}
        body = Anthropometry(a.sex, near(a.stature_m), lengths)
    scales = {k: round(near(v), 6) for k, v in sorted(of.segment_scales.items())}
    stature = body.stature_m if body is not None else near(of.stature_m)
    return replace(spec, stature_m=stature, segment_scales=scales, build=near(of.build),
                   anthropometry=body, twin_of=of.id)  # fmt: skip


@dataclass(frozen=True)
class Activity:
    """A stay at a spot: ``kind`` is ``stand``, ``work`` or ``turn``; ``facing_rad`` the
    heading the person turns to (world yaw, 0 = +x)."""

    start_s: float
    end_s: float
    kind: str
    facing_rad: float


@dataclass(frozen=True)
class Encounter:
    """A planned close encounter: ``kind`` is ``pass``, ``cross`` or ``side``;
    ``partner`` the other person's id; ``planned_m`` the planned closest distance (pass,
    cross) or spacing (side) of the pelvis centres; ``start_s`` when it was planned."""

    start_s: float
    kind: str
    partner: int
    planned_m: float


@dataclass(frozen=True)
class PathSample:
    """A path at sample times (arrays (T,) or (T, 2)): ``xy`` m, ``yaw`` rad (unwrapped),
    ``speed`` m/s, ``yaw_rate`` rad/s, ``present``."""

    xy: FloatArray
    yaw: FloatArray
    speed: FloatArray
    yaw_rate: FloatArray
    present: NDArray[np.bool_]


@dataclass(frozen=True)
class PathTrack:
    """A person's planned path on the 50 Hz grid ``times_s`` (N,).

    Attributes:
        xy: (N, 2) pelvis position on the floor; yaw: (N,) heading, unwrapped (rad).
        speed: (N,) ground speed; present: (N,) inside the room.
        activities: the stays at spots, in time order.
        encounters: the close encounters the person took part in, in time order.
    """

    times_s: FloatArray
    xy: FloatArray
    yaw: FloatArray
    speed: FloatArray
    present: NDArray[np.bool_]
    activities: tuple[Activity, ...] = field(default_factory=tuple)
    encounters: tuple[Encounter, ...] = field(default_factory=tuple)

    def sample(self, times: FloatArray) -> PathSample:
        """Linear interpolation at ``times`` (s); present only if both neighbours are."""
        t = np.asarray(times, dtype=float)
        xy = np.stack([np.interp(t, self.times_s, self.xy[:, j]) for j in range(2)], axis=-1)
        yaw = np.interp(t, self.times_s, self.yaw)
        rate = np.gradient(self.yaw, self.times_s)
        i = np.clip(np.searchsorted(self.times_s, t, side="right") - 1, 0, len(self.times_s) - 2)
        present = self.present[i] & self.present[i + 1]
        return PathSample(
            xy,
            yaw,
            np.interp(t, self.times_s, self.speed),
            np.interp(t, self.times_s, rate),
            present,
        )


@dataclass(frozen=True)
class DoorPoints:
    """The door: ``inside`` (2,) at the walking margin, ``outside`` (2,) 1 m out (m)."""

    inside: FloatArray
    outside: FloatArray


def door_points(config: SimConfig) -> DoorPoints:
    """Where people enter and leave."""
    r = config.room
    hx, hy, m, o = r.width_m / 2, r.depth_m / 2, r.walk_margin_m, r.door_offset_m
    if r.door_wall in ("south", "north"):
        s = -1.0 if r.door_wall == "south" else 1.0
        x = float(np.clip(o, -hx + 0.5, hx - 0.5))
        return DoorPoints(np.array([x, s * (hy - m)]), np.array([x, s * (hy + 1.0)]))
    s = -1.0 if r.door_wall == "west" else 1.0
    y = float(np.clip(o, -hy + 0.5, hy - 0.5))
    return DoorPoints(np.array([s * (hx - m), y]), np.array([s * (hx + 1.0), y]))


class _Planner:
    """The state of the joint path simulation (internal)."""

    def __init__(
        self,
        config: SimConfig,
        people: tuple[PersonSpec, ...],
        prescribed: dict[int, FloatArray],
        seed: int,
    ) -> None:
        self.cfg, self.people, self.prescribed = config, people, prescribed
        self.rngs = [rng_for(seed, "path", p.id) for p in people]
        P = len(people)
        door = door_points(config)
        self.door_in, self.door_out = door.inside, door.outside
        self.pos = np.tile(self.door_out, (P, 1))
        self.vel = np.zeros((P, 2))
        self.yaw = np.zeros(P)
        self.mode = np.full(P, _WAIT)
        self.goal = np.zeros((P, 2))
        self.route: list[list[FloatArray]] = [[] for _ in range(P)]
        self.leaving = np.zeros(P, dtype=bool)
        self.transit = np.zeros(P, dtype=bool)  # walking through the door: no walls
        self.stay_end = np.zeros(P)
        self.facing = np.zeros(P)
        self.still = np.zeros(P)  # time without getting 0.1 m nearer the target
        self.best = np.full(P, np.inf)  # nearest distance to the target so far
        self.kind = [""] * P
        self.stay_start = np.zeros(P)
        self.activities: list[list[Activity]] = [[] for _ in range(P)]
        r = config.room
        self.half = np.array([r.width_m / 2, r.depth_m / 2])
        self.margin = r.walk_margin_m
        reserved = [v[:: int(0.5 / PATH_DT_S)] for v in prescribed.values()]
        self.reserved = np.concatenate([self.door_in[None], *reserved])
        # Encounters and absences (issue 16): streams of their own, so that scenes without
        # them are unchanged.
        self.enc_rngs = [rng_for(seed, "path", p.id, "encounter") for p in people]
        self.abs_rngs = [rng_for(seed, "path", p.id, "absence") for p in people]
        self.enter_at = np.array([np.inf if p.enter_s is None else p.enter_s for p in people])
        self.away = np.zeros(P, dtype=bool)  # walking out by the door to come back
        self.absence_u = np.zeros(P)  # the draw of the next absence's duration
        self.dwell = np.full(P, np.nan)  # imposed duration of the next stay (unseen spot)
        self.partner = np.full(P, -1)
        self.planned = np.zeros(P)  # the encounter's planned distance (m)
        self.enc_kind = [""] * P  # pass, cross, side; join (to the meeting), wait (for it)
        self.pending: list[FloatArray | None] = [None] * P  # side: goal after the meeting
        self.speed_cap = np.full(P, np.inf)
        self.lane: list[FloatArray | None] = [None] * P  # an encounter line's start point
        self.encounters: list[list[Encounter]] = [[] for _ in range(P)]
        pc = config.population
        self.hidden = uncovered_spots(config, seed) if pc.offview_prob > 0 else np.zeros((0, 2))

    # -------------------------------------------------------------- choices
    def _occupied(self, i: int) -> FloatArray:
        pts = [self.pos[j] for j in range(len(self.people)) if j != i and self.active(j)]
        pts += [
            self.goal[j]
            for j in range(len(self.people))
            if j != i and self.mode[j] == _WALK and not self.transit[j]
        ]
        stack = np.array(pts).reshape(-1, 2)
        return np.concatenate([stack, self.reserved])

    def choose_goal(self, i: int) -> FloatArray:
        rng = self.rngs[i]
        lim = self.half - self.margin
        cands = (rng.random((40, 2)) * 2 - 1) * lim
        occ = self._occupied(i)
        if occ.size:
            dist = np.linalg.norm(cands[:, None] - occ[None], axis=-1).min(axis=1)
        else:
            dist = np.full(len(cands), np.inf)
        own = np.linalg.norm(cands - self.pos[i], axis=1)
        ok = (dist >= self.cfg.population.spot_spacing_m) & (own >= 1.0)
        k = int(np.argmax(ok)) if ok.any() else int(np.argmax(np.minimum(dist, 3.0) + 0.1 * own))
        return np.asarray(cands[k])

    def start_stay(self, i: int, t: float, first: bool = False) -> None:
        pc, rng = self.cfg.population, self.rngs[i]
        w = np.array([pc.stand_weight, pc.work_weight, pc.turn_weight])
        kind = ("stand", "work", "turn")[int(rng.choice(3, p=w / w.sum()))]
        dur = pc.dwell_min_s + (pc.dwell_max_s - pc.dwell_min_s) * rng.random()
        if first:
            dur *= rng.random()
        turn = rng.uniform(-1, 1)
        if not math.isnan(self.dwell[i]):  # a long stay at an unseen spot: no turning
            dur, self.dwell[i] = float(self.dwell[i]), math.nan
            kind = "stand" if kind == "turn" else kind
        if kind == "turn":
            dur = min(dur, 3.0)
            facing = self.yaw[i] + np.sign(turn) * np.radians(90 + 90 * abs(turn))
        elif kind == "stand":
            facing = self.yaw[i] + np.radians(60) * turn
        else:
            facing = rng.uniform(-np.pi, np.pi)
        self.mode[i] = _STAY
        leave = self.people[i].leave_s
        end = t + dur if leave is None or leave <= t else min(t + dur, leave)
        self.stay_start[i], self.stay_end[i] = t, end
        self.facing[i], self.kind[i] = facing, kind

    def end_stay(self, i: int, t: float) -> None:
        self.activities[i].append(
            Activity(float(self.stay_start[i]), float(t), self.kind[i], float(self.facing[i]))
        )
        spec = self.people[i]
        if spec.leave_s is not None and t >= spec.leave_s:
            self.route[i] = [self.door_in.copy(), self.door_out.copy()]
            self.leaving[i] = self.transit[i] = True
        else:
            self.new_goal(i, t)
        self.mode[i], self.still[i], self.best[i] = _WALK, 0.0, np.inf

    def new_goal(self, i: int, t: float) -> None:
        """After a stay: step out for an absence, meet someone, go to an unseen spot, or
        (by default) walk to a plain goal."""
        pc = self.cfg.population
        u_out, u_hide, u_spot, self.absence_u[i] = self.abs_rngs[i].random(4)
        u_meet = self.enc_rngs[i].random()
        if u_out < pc.reenter_prob and t + 10.0 + pc.absence_min_s < self.cfg.seconds:
            self.route[i] = [self.door_in.copy(), self.door_out.copy()]
            self.leaving[i] = self.transit[i] = self.away[i] = True
            return
        if u_meet < pc.encounter_prob and self.try_encounter(i, t):
            return
        if u_hide < pc.offview_prob and len(self.hidden):
            occ = self._occupied(i)
            dist = np.linalg.norm(self.hidden[:, None] - occ[None], axis=-1).min(axis=1)
            own = np.linalg.norm(self.hidden - self.pos[i], axis=1)
            ok = np.flatnonzero((dist >= pc.spot_spacing_m) & (own >= 1.0))
            k = int(ok[int(u_spot * len(ok))]) if len(ok) else int(np.argmax(dist))
            self.goal[i] = self.hidden[k].copy()
            self.route[i] = [self.goal[i]]
            self.dwell[i] = pc.absence_min_s + (pc.absence_max_s - pc.absence_min_s) * u_spot
            return
        self.goal[i] = self.choose_goal(i)
        self.route[i] = [self.goal[i]]

    # -------------------------------------------------------------- encounters
    def can_partner(self, j: int, t: float) -> bool:
        """Whether person j can take part in an encounter now: at rest at a spot, in the
        room, in no other encounter and not about to leave."""
        leave = self.people[j].leave_s
        return bool(
            j not in self.prescribed
            and self.mode[j] == _STAY
            and not self.vel[j].any()
            and self.partner[j] < 0
            and not self.leaving[j]
            and (np.abs(self.pos[j]) < self.half - 0.25).all()
            and (leave is None or leave > t + 5.0)
        )

    def try_encounter(self, i: int, t: float) -> bool:
        """Plan an encounter of person i (at rest, ending a stay) with someone at rest;
        every draw is made whatever the outcome. False if nobody fits."""
        pc, rng = self.cfg.population, self.enc_rngs[i]
        w = np.array([pc.pass_weight, pc.cross_weight, pc.side_weight])
        kind = ("pass", "cross", "side")[int(rng.choice(3, p=w / w.sum()))]
        d = float(rng.uniform(pc.pass_distance_min_m, pc.pass_distance_max_m))
        spacing = float(rng.uniform(pc.side_distance_min_m, pc.side_distance_max_m))
        stretch = float(rng.uniform(pc.side_stretch_min_m, pc.side_stretch_max_m))
        side, lag = (1.0 if v < 0.5 else -1.0 for v in rng.random(2))
        lim = self.half - self.margin
        cands = (rng.random((64, 2)) * 2 - 1) * lim
        headings = rng.uniform(-np.pi, np.pi, 12)
        order = rng.permutation(len(self.people))
        if self.vel[i].any() and math.hypot(*self.vel[i]) > 0.05:
            return False
        a = self.pos[i]
        for j in (int(j) for j in order):
            if j == i or not self.can_partner(j, t):
                continue
            b = self.pos[j]
            if kind == "pass":
                pg = pass_goals(a, b, d, side, lim)
                if pg is not None:
                    self._pair(i, j, "pass", d, t)
                    self._walk(i, pg.goal_a)
                    self._end_partner_stay(j, t, pg.goal_b)
                    return True
            elif kind == "cross":
                speeds = (self.people[i].speed_mps, self.people[j].speed_mps)
                cg = cross_goals(a, b, speeds, d, lag, cands, lim)
                if cg is not None:
                    self._pair(i, j, "cross", d, t)
                    self._walk(i, cg.goal_a)
                    self._end_partner_stay(j, t, cg.goal_b)
                    return True
            else:
                sg = side_goals(a, b, spacing, stretch, headings, lim)
                if sg is not None:
                    self._pair(i, j, "side", spacing, t)
                    self.enc_kind[i], self.enc_kind[j] = "join", "wait"
                    self.pending[i], self.pending[j] = sg.goal_a, sg.goal_b
                    self._walk(i, sg.meet, lane=False)
                    self.stay_end[j] = np.inf  # waits until joined
                    return True
        return False

    def repulsion(self, i: int, j: int) -> float:
        """Factor on the social repulsion of j on i: ``encounter_repulsion`` between
        partners, unless pushed off their plan (closer than 0.9 times the planned
        distance: then in full, so that they sidestep instead of jamming)."""
        if j != self.partner[i]:
            return 1.0
        if math.hypot(*(self.pos[i] - self.pos[j])) < 0.9 * self.planned[i]:
            return 1.0
        return float(self.cfg.population.encounter_repulsion)

    def _pair(self, i: int, j: int, kind: str, planned_m: float, t: float) -> None:
        self.partner[i], self.partner[j] = j, i
        self.planned[i] = self.planned[j] = planned_m
        self.enc_kind[i] = self.enc_kind[j] = kind
        self.encounters[i].append(Encounter(t, kind, j, planned_m))
        self.encounters[j].append(Encounter(t, kind, i, planned_m))

    def _walk(self, i: int, goal: FloatArray, lane: bool = True) -> None:
        """Walk to ``goal``; with ``lane``, along the straight line from here."""
        self.goal[i] = np.asarray(goal, dtype=float).copy()
        self.route[i] = [self.goal[i]]
        self.mode[i], self.still[i], self.best[i] = _WALK, 0.0, np.inf
        self.lane[i] = self.pos[i].copy() if lane else None

    def _end_partner_stay(self, j: int, t: float, goal: FloatArray) -> None:
        self.activities[j].append(
            Activity(float(self.stay_start[j]), float(t), self.kind[j], float(self.facing[j]))
        )
        self._walk(j, goal)

    def start_side(self, i: int, t: float) -> None:
        """Person i has joined its waiting partner: both walk the stretch side by side,
        on parallel lines (their actual offset) at the slower one's speed."""
        j = self.partner[i]
        goal_j, goal_i = self.pending[j], self.pending[i]
        if goal_j is None or goal_i is None:  # (set together in try_encounter)
            return
        parallel = goal_j + (self.pos[i] - self.pos[j])
        lim = self.half - self.margin
        self._walk(i, parallel if (np.abs(parallel) <= lim).all() else goal_i)
        self._end_partner_stay(j, t, goal_j)
        self.enc_kind[i] = self.enc_kind[j] = "side"
        self.speed_cap[i] = self.speed_cap[j] = min(
            self.people[i].speed_mps, self.people[j].speed_mps
        )

    def end_encounter(self, i: int, t: float) -> None:
        """End person i's encounter (arrived, or stuck); a partner still waiting to be
        joined ends its stay now."""
        j = int(self.partner[i])
        if j < 0:
            return
        if self.enc_kind[j] == "wait":
            self.stay_end[j] = t
        for k in (i, j):
            self.partner[k], self.enc_kind[k], self.pending[k], self.lane[k] = -1, "", None, None
            self.speed_cap[k] = np.inf

    def active(self, j: int) -> bool:
        return bool(self.mode[j] in (_WALK, _STAY))

    # -------------------------------------------------------------- dynamics
    def forces(self, i: int, others: FloatArray, weights: list[float] | None = None) -> FloatArray:
        """Social-force acceleration (2,) of walker i among ``others`` (n, 2) positions,
        the repulsion from each scaled by ``weights`` (n,) if given (encounters)."""
        px, py = float(self.pos[i, 0]), float(self.pos[i, 1])
        tx, ty = (float(c) for c in self.route[i][0])
        dist = math.hypot(tx - px, ty - py)
        ex, ey = ((tx - px) / dist, (ty - py) / dist) if dist > 1e-9 else (0.0, 0.0)
        lane = self.lane[i]
        if lane is not None:  # an encounter: keep to the planned straight line
            ex, ey = self._lane_heading(lane, (px, py), (tx, ty), (ex, ey))
        speed = self.people[i].speed_mps
        if self.speed_cap[i] < speed:
            speed = float(self.speed_cap[i])
        v0 = speed * min(1.0, dist / 1.2 + 0.1)
        ax = (v0 * ex - float(self.vel[i, 0])) / _TAU_S
        ay = (v0 * ey - float(self.vel[i, 1])) / _TAU_S
        reach = self.cfg.population.min_separation_m + 0.3
        for k, (ox, oy) in enumerate(others.tolist()):
            dx, dy = px - ox, py - oy
            d = max(math.hypot(dx, dy), 1e-6)
            nx, ny = dx / d, dy / d
            aniso = 0.3 + 0.35 * (1 + min(1.0, max(-1.0, -(nx * ex + ny * ey))))
            mag = _A_SOC * math.exp((reach - d) / _B_SOC) * aniso
            if weights is not None:
                mag *= weights[k]
            ax += mag * (nx - 0.3 * ny)
            ay += mag * (ny + 0.3 * nx)
        if not self.transit[i]:
            hx, hy = float(self.half[0]), float(self.half[1])
            ax += _A_WALL * (
                math.exp((0.3 - px - hx) / _B_WALL) - math.exp((0.3 - hx + px) / _B_WALL)
            )
            ay += _A_WALL * (
                math.exp((0.3 - py - hy) / _B_WALL) - math.exp((0.3 - hy + py) / _B_WALL)
            )
        norm = math.hypot(ax, ay)
        if norm > _ACC_MAX:
            ax, ay = ax * _ACC_MAX / norm, ay * _ACC_MAX / norm
        return np.array([ax, ay])

    @staticmethod
    def _lane_heading(
        start: FloatArray,
        p: tuple[float, float],
        goal: tuple[float, float],
        direct: tuple[float, float],
    ) -> tuple[float, float]:
        """Unit heading toward a point ``_LOOKAHEAD_M`` further along the line from
        ``start`` to ``goal`` than ``p``'s projection on it (pure pursuit): a walker pushed
        off its planned line by others steers back to it; ``direct`` (toward the goal)
        once the point would pass the goal."""
        sx, sy = float(start[0]), float(start[1])
        lx, ly = goal[0] - sx, goal[1] - sy
        length = math.hypot(lx, ly)
        if length < 1e-9:
            return direct
        ux, uy = lx / length, ly / length
        along = (p[0] - sx) * ux + (p[1] - sy) * uy + _LOOKAHEAD_M
        if along >= length:
            return direct
        ax, ay = sx + along * ux - p[0], sy + along * uy - p[1]
        norm = math.hypot(ax, ay)
        return (ax / norm, ay / norm) if norm > 1e-9 else direct

    def separate(self, i: int, new: FloatArray, others: FloatArray) -> FloatArray:
        """Shorten the step of person i so that no pair comes closer than the minimum."""
        sep2 = self.cfg.population.min_separation_m**2
        px, py = float(self.pos[i, 0]), float(self.pos[i, 1])
        sx, sy = float(new[0]) - px, float(new[1]) - py
        a = sx * sx + sy * sy
        s = 1.0
        for ox, oy in others.tolist():
            rx, ry = px - ox, py - oy
            b = 2 * (rx * sx + ry * sy)
            c = rx * rx + ry * ry - sep2
            if c < 0:  # already too close (pushed by a clip): only moving apart is allowed
                if b < 0:
                    s = 0.0
                continue
            disc = b * b - 4 * a * c
            if a > 0 and disc >= 0:
                root = (-b - math.sqrt(disc)) / (2 * a)
                if 0 <= root < s:
                    s = max(0.0, root * 0.98)
        return np.array([px + s * sx, py + s * sy])


def plan_paths(
    config: SimConfig,
    people: tuple[PersonSpec, ...],
    prescribed: dict[int, FloatArray] | None = None,
    seed: int = 0,
) -> list[PathTrack]:
    """Plan everyone's path together on the 50 Hz grid over ``[0, seconds + 1]``.

    Args:
        config: the scene configuration.
        people: the people (procedural and motion-capture ones).
        prescribed: pelvis floor positions (N, 2) on the grid of people whose motion is
            fixed (motion-capture clips), by person index; they are obstacles.
        seed: scene seed (each person has its own stream ``("path", id)``).

    Returns:
        One :class:`PathTrack` per person (the prescribed ones copied through).
    """
    _check(config.population)
    prescribed = prescribed or {}
    n = int(np.ceil((config.seconds + 1.0) / PATH_DT_S)) + 1
    times = np.arange(n, dtype=np.float64) * np.float64(PATH_DT_S)
    pl = _Planner(config, people, prescribed, seed)
    P = len(people)
    out_xy, out_yaw = np.zeros((n, P, 2)), np.zeros((n, P))
    out_speed, out_present = np.zeros((n, P)), np.zeros((n, P), dtype=bool)
    sep = config.population.min_separation_m
    inward = pl.door_in - pl.door_out
    for i, spec in enumerate(people):
        pl.yaw[i] = np.arctan2(inward[1], inward[0])  # people waiting outside face the door
        if i in prescribed:
            pl.mode[i] = _STAY
            pl.stay_end[i] = np.inf
        elif spec.enter_s is None:
            pl.pos[i] = pl.choose_goal(i)
            pl.yaw[i] = pl.rngs[i].uniform(-np.pi, np.pi)
            pl.mode[i] = _STAY
            pl.start_stay(i, 0.0, first=True)
    for k, t in enumerate(times):
        for i in prescribed:
            pl.pos[i] = prescribed[i][k]
        for i in range(P):
            if pl.mode[i] == _WAIT and t >= pl.enter_at[i]:
                act = [j for j in range(P) if pl.active(j)]
                if all(np.linalg.norm(pl.pos[j] - pl.door_out) > sep + 0.1 for j in act):
                    pl.pos[i], pl.mode[i] = pl.door_out.copy(), _WALK
                    pl.route[i] = [pl.door_in.copy()]
                    pl.transit[i] = True
                    pl.leaving[i] = pl.away[i] = False  # (back from an absence)
            elif pl.mode[i] == _STAY and i not in prescribed and t >= pl.stay_end[i]:
                pl.end_stay(i, t)
        for i in range(P):
            if i in prescribed or not pl.active(i):
                continue
            if pl.mode[i] == _STAY:  # come to rest smoothly after arriving
                if not pl.vel[i].any():
                    continue
                pl.vel[i] *= math.exp(-PATH_DT_S / 0.2)
                if math.hypot(*pl.vel[i]) < 0.01:
                    pl.vel[i] = 0.0
                    continue
                act = [j for j in range(P) if j != i and pl.active(j)]
                new = pl.separate(i, pl.pos[i] + pl.vel[i] * PATH_DT_S, pl.pos[act])
                pl.vel[i], pl.pos[i] = (new - pl.pos[i]) / PATH_DT_S, new
                continue
            act = [j for j in range(P) if j != i and pl.active(j)]
            others = pl.pos[act] if act else np.zeros((0, 2))
            weights = None
            if pl.partner[i] >= 0:
                weights = [pl.repulsion(i, j) for j in act]
            pl.vel[i] += pl.forces(i, others, weights) * PATH_DT_S
            vmax = 1.3 * people[i].speed_mps
            sp = math.hypot(*pl.vel[i])
            if sp > vmax:
                pl.vel[i] *= vmax / sp
            new = pl.pos[i] + pl.vel[i] * PATH_DT_S
            if not pl.transit[i]:
                new = np.clip(new, -pl.half + 0.25, pl.half - 0.25)
            new = pl.separate(i, new, others)
            pl.vel[i] = (new - pl.pos[i]) / PATH_DT_S
            pl.pos[i] = new
            dist = math.hypot(*(pl.route[i][0] - pl.pos[i]))
            if dist < pl.best[i] - 0.1:
                pl.best[i], pl.still[i] = dist, 0.0
            else:
                pl.still[i] += PATH_DT_S
            waypoint = bool(pl.transit[i])
            stuck = pl.still[i] > _STUCK_S
            inside = bool((np.abs(pl.pos[i]) < pl.half - 0.25).all())
            arrive = _MEET_M if pl.enc_kind[i] == "join" else _ARRIVE_M
            reached = dist < (0.5 if waypoint else arrive) and (inside or pl.leaving[i])
            if reached or (stuck and pl.transit[i] and inside):
                pl.best[i], pl.still[i] = np.inf, 0.0
                pl.route[i].pop(0)
                if not pl.route[i]:
                    entered = pl.transit[i] and not pl.leaving[i]
                    pl.transit[i] = False
                    if pl.leaving[i] and pl.away[i]:  # wait outside, then come back
                        pl.mode[i], pl.vel[i] = _WAIT, 0.0
                        pl.enter_at[i] = float(t) + _absence(config, float(t), pl.absence_u[i])
                    elif pl.leaving[i]:
                        pl.mode[i], pl.vel[i] = _GONE, 0.0
                    elif entered:
                        pl.goal[i] = pl.choose_goal(i)
                        pl.route[i] = [pl.goal[i]]
                    elif pl.enc_kind[i] == "join":
                        pl.start_side(i, float(t))
                    else:
                        pl.end_encounter(i, float(t))
                        pl.start_stay(i, float(t))
            elif stuck and not pl.transit[i]:
                pl.end_encounter(i, float(t))
                pl.goal[i] = pl.choose_goal(i)
                pl.route[i] = [pl.goal[i]]
                pl.best[i], pl.still[i] = np.inf, 0.0
        for m in prescribed:  # clips do not yield: push procedural people out of their way
            for j in range(P):
                if j == m or j in prescribed or not pl.active(j):
                    continue
                d = pl.pos[j] - pl.pos[m]
                dist = float(np.linalg.norm(d))
                if dist < sep:
                    pl.pos[j] = pl.pos[m] + d / max(dist, 1e-6) * sep * 1.001
        for i in range(P):
            if i in prescribed:
                continue
            sp = math.hypot(*pl.vel[i])
            if pl.mode[i] == _WALK and sp > 0.25:
                target = np.arctan2(pl.vel[i][1], pl.vel[i][0])
            elif pl.mode[i] == _STAY:
                target = pl.facing[i]
            else:
                target = pl.yaw[i]
            delta = (float(target) - pl.yaw[i] + math.pi) % (2 * math.pi) - math.pi
            if pl.mode[i] == _STAY and pl.kind[i] != "turn":
                pl.facing[i] = pl.yaw[i] + delta  # unwrap the facing once
            lim = _YAW_RATE * PATH_DT_S
            pl.yaw[i] += min(lim, max(-lim, delta))
        out_xy[k] = pl.pos
        out_yaw[k] = pl.yaw
        out_speed[k] = np.linalg.norm(pl.vel, axis=1)
        in_room = (np.abs(pl.pos) < pl.half).all(axis=1)
        out_present[k] = in_room & ((pl.mode == _WALK) | (pl.mode == _STAY))
    for i in range(P):
        if pl.mode[i] == _STAY and i not in prescribed:
            pl.end_stay(i, float(times[-1]))
    return [
        PathTrack(
            times,
            out_xy[:, i].copy(),
            out_yaw[:, i].copy(),
            out_speed[:, i].copy(),
            out_present[:, i].copy(),
            tuple(pl.activities[i]),
            tuple(pl.encounters[i]),
        )
        for i in range(P)
    ]


def _absence(config: SimConfig, t: float, u: float) -> float:
    """The time (s) a person who reached the outside of the door at ``t`` waits there:
    ``absence_min_s + u (absence_max_s - absence_min_s)``, shortened (not below the
    minimum) so that they are back 5 s before the end."""
    pc = config.population
    wait = pc.absence_min_s + (pc.absence_max_s - pc.absence_min_s) * u
    return float(max(pc.absence_min_s, min(wait, config.seconds - 5.0 - t)))


def _check(pc: PeopleConfig) -> None:
    """Cross-field checks of the encounter and absence parameters."""
    pairs = (
        ("pass_distance", pc.pass_distance_min_m, pc.pass_distance_max_m),
        ("side_distance", pc.side_distance_min_m, pc.side_distance_max_m),
        ("side_stretch", pc.side_stretch_min_m, pc.side_stretch_max_m),
        ("absence", pc.absence_min_s, pc.absence_max_s),
    )
    for name, lo, hi in pairs:
        if lo > hi:
            raise ConfigError(f"population.{name}_min must not exceed {name}_max ({lo} > {hi})")
    if pc.encounter_prob > 0 and pc.pass_weight + pc.cross_weight + pc.side_weight <= 0:
        raise ConfigError(
            "population: pass_weight + cross_weight + side_weight must be > 0 "
            "when encounter_prob > 0"
        )

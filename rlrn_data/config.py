"""Settings of the dataset generator: one frozen dataclass per component, presets as named instances.

Units are in brackets in each field's comment. ``DatasetConfig.from_dict`` rejects unknown keys
(listing the valid ones) and every ``__post_init__`` checks ranges, so a bad setting fails before a
simulation starts. Configs are plain data: they round-trip through JSON (``to_dict``/``from_dict``)
and are never executed.

Coordinate conventions used throughout ``rlrn_data`` (the paper's, Section III):

* ego frame at the sample time t: origin at the ego's centre, ``x`` lateral (positive to the ego's
  right), ``y`` longitudinal (positive ahead);
* headings ``theta`` in radians relative to the ego's heading at t, positive counter-clockwise
  (to the left), wrapped to (-pi, pi];
* velocities ``vx, vy`` are each vehicle's ground velocity expressed in the ego frame at t (a
  rotation, no subtraction), so the ego's own history keeps its speed; subtract the ego's ``vy`` for
  velocities relative to the ego. The paper says "relative velocity" without fixing which.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from rlrn_common import settings
from rlrn_common.files import read_json

from .errors import ConfigError

# Bump when the generator's output changes for the same settings (a new raster, label or ghost
# model...): it is part of every dataset fingerprint, so a resume never mixes old and new shards.
MAX_SEED = 2**31 - 1  # SUMO's --seed is a signed 32-bit integer
CONTENT_VERSION = 8  # 5: the expert drives the egos; 6: a scene serves one N_v; 7: the IDM expert, events, agent BEVs;
#                     8: phantoms move by SUMO's Euler update (rlrn_data.ghosts)

PLACEMENTS = ("uniform", "lane", "ahead")
BEV_VEHICLES = ("agents", "all")
GHOST_KINDS = ("phantom", "displaced")
SPLITS = ("train", "eval")
MAX_AGENTS = 16  # ego + normal + ghosts, a hard cap for the dense attention of the trainer
MAX_ROUTE_POINTS = 64  # waypoints: 8x the paper's; each one is planned along the lane graph every sample


MAX_NAME_CHARS = 100  # a dataset's name, shown in the card's title


def _finite(x: Any) -> bool:
    """A real number (not a bool), finite."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check(cond: bool, what: str, value: Any, allowed: str) -> None:
    if not cond:
        raise ConfigError(f"{what} = {value!r} is out of range (allowed: {allowed})")


@dataclass(frozen=True)
class SimConfig:
    """How SUMO is run."""

    scenario: str = "highway"  # registered scenario name or a folder holding one .sumocfg
    step_length: float = 0.1  # [s] SUMO step
    warmup: float = 60.0  # [s] simulated before the first sample (and until every vehicle is inserted)
    max_sim_time: float = 7200.0  # [s] a job gives up (and says so) if its quota is not met by then
    ego_vtypes: tuple[str, ...] = ("behaviour",)  # vType ids whose vehicles serve as egos
    lanechange_duration: float = 3.0  # [s] SUMO --lanechange.duration: continuous lane changes (0: instant)
    check_junction_collisions: bool = True  # SUMO --collision.check-junctions: also inside junctions
    collision_mingap_factor: float = 0.0  # [-] SUMO --collision.mingap-factor: a collision is a bumper gap below
    #                                       this x the follower's minGap; 0: physical contact only (SUMO's
    #                                       default, 1 x minGap = 2.5 m, would count an IDM driver that keeps
    #                                       Treiber's s0 = 2 m in a jam as colliding)
    expert_from: float = 30.0  # [s] SUMO's own model drives the egos until then (the insertion transient,
    #                            when every vehicle starts at once); the expert drives them afterwards

    def __post_init__(self) -> None:
        _check(0.01 <= self.step_length <= 1.0, "sim.step_length", self.step_length, "0.01..1 s")
        _check(self.warmup >= 0, "sim.warmup", self.warmup, ">= 0 s")
        _check(self.max_sim_time > self.warmup, "sim.max_sim_time", self.max_sim_time, "> sim.warmup")
        _check(len(self.ego_vtypes) > 0, "sim.ego_vtypes", self.ego_vtypes, "at least one vType id")
        _check(self.lanechange_duration >= 0, "sim.lanechange_duration", self.lanechange_duration, ">= 0 s")
        _check(0 <= self.collision_mingap_factor <= 1, "sim.collision_mingap_factor", self.collision_mingap_factor,
               "0..1")
        _check(0 <= self.expert_from <= self.warmup, "sim.expert_from", self.expert_from, "0..sim.warmup s")


@dataclass(frozen=True)
class SamplingConfig:
    """What a scene is: which neighbours, how long a history, how far the route looks."""

    history_len: int = 8  # h [states] per agent, the paper's h = 8
    history_interval: float = 0.2  # [s] between two recorded states (a multiple of sim.step_length)
    sample_interval: float = 1.0  # [s] between two scenes of the same ego
    critical_every: int = 1  # [history intervals] ... and a scene every this many history states while its expert
    #                          brakes hard (brake >= 0.5) or is in an emergency (critical-state sampling: a learner
    #                          sees enough hard brakes; the world, and so the closed loop, is unchanged); 0: off
    obs_range: float = 40.0  # R [m] neighbours (and ghosts) lie within this distance of the ego
    route_points: int = 8  # waypoints of the planned path (the paper's eight)
    route_spacing: float = 5.0  # [m] arc length between route waypoints, the first one spacing ahead

    def __post_init__(self) -> None:
        _check(self.history_len >= 2, "sampling.history_len", self.history_len, ">= 2")
        _check(self.history_len <= 64, "sampling.history_len", self.history_len, "<= 64")
        _check(self.history_interval > 0, "sampling.history_interval", self.history_interval, "> 0 s")
        _check(self.sample_interval > 0, "sampling.sample_interval", self.sample_interval, "> 0 s")
        _check(isinstance(self.critical_every, int) and 0 <= self.critical_every <= 100, "sampling.critical_every",
               self.critical_every, "0 (off) .. 100 history intervals")
        _check(0 < self.obs_range <= 500, "sampling.obs_range", self.obs_range, "0 < R <= 500 m")
        _check(1 <= self.route_points <= MAX_ROUTE_POINTS, "sampling.route_points", self.route_points,
               f"1..{MAX_ROUTE_POINTS}")
        _check(self.route_spacing > 0, "sampling.route_spacing", self.route_spacing, "> 0 m")

    @property
    def critical_interval(self) -> float:
        """[s] between two critical scenes of one ego in the expert's own datasets (0: off); a DAgger round's
        rollouts may have their own (:attr:`DatasetConfig.critical_interval`)."""
        return round(self.critical_every * self.history_interval, 9)


@dataclass(frozen=True)
class LabelConfig:
    """The vehicle model that turns recorded kinematics into steer/throttle/brake labels.

    Defaults follow CARLA's default car (Tesla Model 3 physics: wheelbase 2.875 m, front wheels
    70 deg at full lock) so the labels live on CARLA's scale; throttle 1 means the vehicle's
    maximum drive force ``mass * max_drive_accel`` (SUMO's passenger-car accel), brake 1 its maximum
    braking force ``mass * max_brake_decel``: 8 m/s^2, a car's full braking on dry road (about 0.8 g;
    the egos' SUMO ``decel``), so that an emergency stop can brake as hard as SUMO assumes a
    follower can when another vehicle cuts in.
    """

    wheelbase: float = 2.875  # [m]
    max_steer_angle: float = 70.0  # [deg] front-wheel angle at steer = +-1
    min_steer_speed: float = 1.0  # [m/s] below this the yaw rate does not define a steering angle
    mass: float = 1850.0  # [kg]
    drag_area: float = 0.51  # [m^2] drag coefficient times frontal area (c_d * A)
    air_density: float = 1.225  # [kg/m^3]
    rolling_resistance: float = 0.011  # [-] rolling resistance coefficient c_rr
    gravity: float = 9.81  # [m/s^2]
    max_drive_accel: float = 2.6  # [m/s^2] drive force at throttle 1, per unit mass
    max_brake_decel: float = 8.0  # [m/s^2] brake force at brake 1, per unit mass

    def __post_init__(self) -> None:
        # upper bounds far beyond any car: a value such as 1e308 would make the labels inf or NaN
        for name, hi in (("wheelbase", 20.0), ("mass", 1e5), ("max_drive_accel", 30.0), ("max_brake_decel", 30.0),
                         ("gravity", 100.0)):
            v = getattr(self, name)
            _check(0 < v <= hi, f"labels.{name}", v, f"> 0 and <= {hi:g}")
        _check(0 < self.max_steer_angle < 90, "labels.max_steer_angle", self.max_steer_angle, "0..90 deg")
        for name, hi in (("drag_area", 100.0), ("air_density", 100.0), ("rolling_resistance", 1.0),
                         ("min_steer_speed", 100.0)):
            v = getattr(self, name)
            _check(0 <= v <= hi, f"labels.{name}", v, f"0..{hi:g}")


BEHAVIOURS = ("idm", "carla-normal")  # the expert's named behaviours (rlrn_data.agents.expert)


@dataclass(frozen=True)
class ExpertConfig:
    """The rule-based expert that drives the egos (``rlrn_data.agents.expert``).

    Two named behaviours (``behaviour``), as CARLA's ``behavior_types.py`` keeps each driving style as
    one parameter set:

    * ``idm`` (the default): the longitudinal decision is a desired acceleration from the Intelligent
      Driver Model (Treiber, Hennecke and Helbing 2000) in its improved form for speeds above the
      desired one (IIDM, Treiber and Kesting 2013), mixed with the constant-acceleration heuristic
      (the "ACC model", Kesting, Treiber and Helbing 2010) so that a close but faster vehicle cutting in
      is not braked for as if it were standing; the strongest rule-based experts do the same (PDM-Lite,
      the CARLA Leaderboard 2.0 expert, and nuPlan's PDM-Closed, both IDM). An emergency is the rare case
      where the kinematically needed deceleration exceeds ``idm_decel``. Constants ``idm_*`` and the
      controller's ``max_jerk``, ``speed_feedback``.
    * ``carla-normal``: CARLA's BehaviorAgent with its "normal" behaviour (``behavior_types.Normal``,
      ``behavior_agent.py``, ``local_planner.py``, ``controller.py``) taken to SI units and to a
      120 km/h highway, the expert of content version 6; kept to compare against. Constants
      ``speed_decrease`` ... ``braking_time``, ``emergency_decel`` and the PID's ``kp, ki, kd, pid_window``.

    Shared: the cruise speed (``max_speed``, ``speed_lim_dist``, the curve speed), the hazard search
    (``corridor_margin``, the look-ahead), the pedal limits. Where a constant differs from its anchor,
    the comment says why. Throttle and brake are on the scale of :class:`LabelConfig`
    (brake 1 = ``max_brake_decel``).
    """

    behaviour: str = "idm"  # idm | carla-normal (see above)
    max_speed: float = 33.33  # [m/s] cruise ceiling (CARLA normal: 50 km/h in towns; here 120 km/h)
    speed_lim_dist: float = 0.83  # [m/s] cruise at the speed limit minus this (CARLA: 3 km/h)
    # -- idm: Treiber's highway set (T 1.0 s, s0 2 m, delta 4; "Traffic Flow Dynamics", table 11.2), with
    #    PDM-Closed's a = 1.5 m/s^2 (its idm_policies: accel_max 1.5, headway_time 1.5, min_gap 1.0)
    idm_accel: float = 1.5  # [m/s^2] a, the largest acceleration (Treiber's highway set: 1.0; PDM-Closed: 1.5)
    idm_decel: float = 2.0  # [m/s^2] b, the comfortable deceleration (Treiber: 1.5-2.0); an emergency is a
    #                         needed deceleration above it
    idm_headway: float = 1.0  # [s] T, the desired time gap (Treiber's highway set: 1.0 s; PDM-Closed: 1.5 s in
    #                           town), so a follower at 25 m/s keeps 27 m and stays inside R = 40 m
    idm_min_gap: float = 2.0  # [m] s0, the bumper gap kept at standstill (Treiber: 2 m; PDM-Closed: 1 m)
    idm_delta: float = 4.0  # [-] delta, the acceleration exponent (Treiber: 4; PDM-Closed: 10)
    idm_coolness: float = 0.99  # [-] c of the ACC model's mix with the constant-acceleration heuristic
    #                             (Kesting et al. 2010: 0.99); 0 is the plain (improved) IDM
    emergency_gap: float = 1.0  # [m] the needed deceleration stops the closing this far before the bumper
    emergency_gain: float = 2.0  # [-] an emergency brakes at this x the needed deceleration (capped by max_brake),
    #                              so the gap stops shrinking with room to spare
    max_jerk: float = 5.0  # [m/s^3] the commanded acceleration rises at most this fast (comfort: 2-5 m/s^3):
    #                        brake released, throttle pressed gradually; braking may begin at once
    speed_feedback: float = 0.5  # [1/s] feedback on the speed error: the speed the last command planned minus
    #                              the speed reached (zero while SUMO realises every command)
    accel_window: int = 2  # [history states] the other vehicles' acceleration is their speed change over this
    #                        many sampling.history_interval (the last states of their history)
    # -- hazard causes (the hazard_cause column): why the vehicle the expert reacts to is a hazard
    cut_in_window: float = 3.0  # [s] a hazard that became the hazard less than this ago, inside the gap the
    #                             expert keeps, while the ego kept its lane, is a cut-in
    braking_accel: float = 1.0  # [m/s^2] a hazard decelerating harder than this is a braking leader
    closing_speed: float = 0.5  # [m/s] an ego faster than its hazard by more than this is closing on it
    # -- carla-normal
    speed_decrease: float = 2.78  # [m/s] "slow" band: the hazard's speed minus this (CARLA: 10 km/h)
    min_speed: float = 1.39  # [m/s] "match" band: at least this (CARLA: 5 km/h)
    safety_time: float = 3.0  # [s] TTC bands: < T slow, [T, 2T) match, >= 2T cruise (CARLA: 3 s)
    min_closing_speed: float = 4.0  # [m/s] TTC = gap / max(this, v - v_hazard) (CARLA: 1 m/s, which at
    #                                 highway speed means following 3-6 m behind; 4 m/s gives 12-24 m)
    min_proximity: float = 10.0  # [m] the hazard zone reaches at least this far (CARLA: 10 m)
    proximity_time: float = 1.2  # [s] ... and speed limit x this (CARLA: limit [km/h] / 3 in m)
    braking_distance: float = 5.0  # [m] emergency stop when the bumper gap is below this, plus braking_time
    #                                x speed, plus the distance to shed the closing speed (CARLA: 5 m only,
    #                                at town speeds; the proxy rule of the experiments: 3 m + 0.3 s x speed)
    braking_time: float = 0.7  # [s] the speed-proportional part of the braking distance: at 20-25 m/s the
    #                            braking distance is about 20 m, where CARLA's 5 m sits in its following
    #                            band [3, 6) m, scaled by the closing-speed floor (4 m/s over CARLA's 1 m/s)
    emergency_decel: float = 4.5  # [m/s^2] deceleration assumed to shed the closing speed; also the look-ahead's
    kp: float = 0.5  # [1/(m/s)] PID on the speed error (CARLA: 1.0 per km/h = 3.6 per m/s at 20 Hz;
    #                  at our 10 Hz with brake 1 = 8 m/s^2 that overshoots every step; kp 8 dt < 1 does not)
    ki: float = 0.18  # [1/(m/s s)] (CARLA: 0.05 per km/h s), over the last pid_window errors
    kd: float = 0.0  # [s/(m/s)] (CARLA: 0)
    pid_window: int = 10  # [steps] errors kept for the integral and derivative (CARLA: 10)
    # -- shared
    corridor_margin: float = 0.8  # [m] the corridor is the ego's width plus this on each side (CARLA: the lane;
    #                               0.8 m sees a car cutting in about 0.7 s earlier, yet not the next lane)
    max_lateral_accel: float = 4.0  # [m/s^2] curve speed sqrt(a / curvature) (CARLA has none)
    curve_decel: float = 2.0  # [m/s^2] comfortable deceleration towards a curve's speed
    limit_lookahead: float = 40.0  # [m] the speed limit ahead: the lowest over the lanes this far
    path_points: int = 34  # [waypoints] of the expert's planned path, every sampling.route_spacing
    max_throttle: float = 0.75  # [-] (CARLA's local planner: 0.75)
    max_brake: float = 1.0  # [-] the emergency brake, also the controller's cap (CARLA: 0.5)
    accel_tolerance: float = 0.05  # [m/s^2] a step whose realised acceleration differs more is "unrealised"

    def __post_init__(self) -> None:
        _check(self.behaviour in BEHAVIOURS, "expert.behaviour", self.behaviour, ", ".join(BEHAVIOURS))
        for name in ("max_speed", "safety_time", "min_closing_speed", "min_proximity", "emergency_decel",
                     "max_lateral_accel", "curve_decel", "accel_tolerance", "idm_accel", "idm_decel",
                     "idm_headway", "max_jerk", "cut_in_window", "braking_accel"):
            v = getattr(self, name)
            _check(v > 0, f"expert.{name}", v, "> 0")
        for name in ("speed_lim_dist", "speed_decrease", "min_speed", "proximity_time", "braking_distance",
                     "corridor_margin", "limit_lookahead", "kp", "ki", "kd", "braking_time", "idm_min_gap",
                     "emergency_gap", "speed_feedback", "closing_speed"):
            v = getattr(self, name)
            _check(v >= 0, f"expert.{name}", v, ">= 0")
        _check(self.max_speed <= 100, "expert.max_speed", self.max_speed, "0 < v <= 100 m/s")
        _check(self.idm_accel <= 10, "expert.idm_accel", self.idm_accel, "0 < a <= 10 m/s^2")
        _check(self.idm_decel <= 10, "expert.idm_decel", self.idm_decel, "0 < b <= 10 m/s^2")
        _check(self.idm_headway <= 10, "expert.idm_headway", self.idm_headway, "0 < T <= 10 s")
        _check(1 <= self.idm_delta <= 100, "expert.idm_delta", self.idm_delta, "1 <= delta <= 100")
        _check(0 <= self.idm_coolness < 1, "expert.idm_coolness", self.idm_coolness, "0 <= c < 1")
        _check(1 <= self.emergency_gain <= 10, "expert.emergency_gain", self.emergency_gain, "1..10")
        _check(self.speed_feedback <= 10, "expert.speed_feedback", self.speed_feedback, "0..10 1/s")
        _check(1 <= self.accel_window <= 8, "expert.accel_window", self.accel_window, "1..8 history states")
        _check(2 <= self.path_points <= 200, "expert.path_points", self.path_points, "2..200")
        _check(1 <= self.pid_window <= 100, "expert.pid_window", self.pid_window, "1..100")
        _check(0 < self.max_throttle <= 1, "expert.max_throttle", self.max_throttle, "0 < t <= 1")
        _check(0 < self.max_brake <= 1, "expert.max_brake", self.max_brake, "0 < b <= 1")

    @property
    def state_size(self) -> int:
        """Entries of the controller state carried from step to step (the ``expert_state`` column):
        the PID's error window (carla-normal), or the last commanded acceleration, the speed it planned
        and the emergency flag (idm)."""
        return self.pid_window if self.behaviour == "carla-normal" else 3

    def proximity(self, speed_limit):
        """[m] the hazard zone under ``speed_limit`` [m/s]: max(min_proximity, proximity_time x limit)."""
        return np.maximum(self.min_proximity, self.proximity_time * np.asarray(speed_limit, dtype=np.float64))

    def lookahead(self, speed, speed_limit):
        """[m] how far ahead the expert looks for a vehicle (both behaviours): the hazard zone, or the
        distance to stop from ``speed`` [m/s] plus the braking distance if that is longer (numpy arrays
        broadcast)."""
        return np.maximum(self.proximity(speed_limit), self.emergency_distance(speed, 0.0))

    def emergency_distance(self, speed, hazard_speed):
        """[m] carla-normal's braking distance: an emergency stop below this bumper gap to a vehicle ahead.
        ``braking_distance + braking_time v + max(v - v_h, 0)^2 / (2 emergency_decel)``."""
        v = np.asarray(speed, dtype=np.float64)
        closing = np.maximum(v - np.asarray(hazard_speed, dtype=np.float64), 0.0)
        return self.braking_distance + self.braking_time * v + closing ** 2 / (2.0 * self.emergency_decel)


MAX_EVENT_RATE = 0.2  # [1/s] per ego, all events together: each lasts seconds, so more would keep every ego braking


@dataclass(frozen=True)
class EventConfig:
    """Real emergencies (``rlrn_data.events``): background vehicles that brake hard in front of an ego,
    and background vehicles that cut in close in front of it. Without them the expert seldom needs
    to brake hard, so a learner never sees a hard brake and a ghost has nothing to imitate.

    Each ego has its own Poisson schedule of each kind (seeded by the job's seed and the ego's id), so
    every driver of a closed-loop episode meets the same schedule. An event that finds no vehicle to act
    on (no background leader in reach, no vehicle beside and ahead) is tried again at every step for
    ``retry`` seconds, then dropped. Ranges are (low, high), drawn uniformly.
    """

    # The rates and ranges are chosen so that both ends of the issue's figures can hold at once: a train split
    # with >= 2 % hard brakes (2.6 % on `default`) and an expert that brakes hard (> 3 m/s^2) at most about 20
    # times per 100 km in the closed loop (20.4 measured, 20 egos x 3 seeds x 120 s). A braking leader makes
    # one hard brake in the loop but about a dozen hard-brake samples (critical-state sampling), so the leaders
    # brake long, to 5-45 % of their speed; a cut-in makes a hard brake in the loop more often than in the data
    # (it seldom needs brake >= 0.5), so cut-ins are rarer.
    brake_rate: float = 1.0 / 360.0  # [1/s] per ego: its leader (a background vehicle) brakes hard
    brake_reach: float = 60.0  # [m] ... when it is within this bumper gap ahead in the ego's lane
    brake_decel: tuple[float, float] = (4.5, 7.5)  # [m/s^2] how hard it brakes (background cars may brake 9)
    brake_to: tuple[float, float] = (0.05, 0.45)  # [-] to this fraction of its speed
    brake_hold: tuple[float, float] = (1.0, 4.0)  # [s] holds that speed this long, then drives on
    cut_in_rate: float = 1.0 / 300.0  # [1/s] per ego: a background vehicle beside it changes into its lane
    cut_in_gap: tuple[float, float] = (3.0, 20.0)  # [m] bumper gap ahead of the ego, picked when it starts
    cut_in_slower: tuple[float, float] = (0.0, 4.0)  # [m/s] the cutter sheds this much speed while it changes
    retry: float = 5.0  # [s] an event that finds no vehicle tries again this long

    def __post_init__(self) -> None:
        for name in ("brake_rate", "cut_in_rate"):
            v = getattr(self, name)
            _check(0 <= v <= MAX_EVENT_RATE, f"events.{name}", v,
                   f"0..{MAX_EVENT_RATE:g} per s and ego (an event lasts seconds: more would keep every ego braking)")
        total = self.brake_rate + self.cut_in_rate
        _check(total <= MAX_EVENT_RATE, "events.brake_rate + events.cut_in_rate", round(total, 6),
               f"<= {MAX_EVENT_RATE:g} per s and ego (an event lasts seconds: more would keep every ego braking)")
        _check(self.brake_reach > 0, "events.brake_reach", self.brake_reach, "> 0 m")
        _check(self.retry >= 0, "events.retry", self.retry, ">= 0 s")
        for name, lo, hi in (("brake_decel", 0.5, 9.0), ("brake_to", 0.0, 1.0), ("brake_hold", 0.0, 60.0),
                             ("cut_in_gap", 0.0, 100.0), ("cut_in_slower", 0.0, 20.0)):
            v = getattr(self, name)
            _check(len(v) == 2 and lo <= v[0] <= v[1] <= hi, f"events.{name}", list(v),
                   f"[low, high] with {lo:g} <= low <= high <= {hi:g}")


@dataclass(frozen=True)
class GhostConfig:
    """How ghosts are sampled (paper V-A: Gaussian speed and heading around the scene averages).

    ``placements`` and ``kinds`` are (name, weight) mixes; each ghost draws one of each.
    The averages are taken over the real vehicles (ego included) within ``context_range`` of the
    ego: on a loop a global average heading means nothing, so the local one is used.
    """

    max_ghosts: int = 2  # [ghosts] the largest n_ghost any split may ask for
    speed_sigma: float = 3.0  # [m/s] std of a ghost's speed around the local mean speed
    heading_sigma: float = 15.0  # [deg] std of a ghost's heading around the local mean heading
    context_range: float = 40.0  # [m] real vehicles within this distance define the averages
    accel_sigma: float = 1.0  # [m/s^2] std of the constant acceleration of a ghost's own history
    yaw_rate_sigma: float = 0.1  # [rad/s] std of the constant yaw rate of a ghost's own history
    min_distance: float = 5.0  # [m] no ghost closer than this to the ego centre
    ahead_decel: float = 4.5  # [m/s^2] `ahead` ghosts lie within the ego's braking distance v^2/(2a)
    lane_heading_sigma: float = 3.0  # [deg] heading noise of `lane` and `ahead` ghosts around the lane
    placements: tuple[tuple[str, float], ...] = (("uniform", 1.0),)
    kinds: tuple[tuple[str, float], ...] = (("phantom", 1.0),)

    def __post_init__(self) -> None:
        _check(0 <= self.max_ghosts <= 8, "ghosts.max_ghosts", self.max_ghosts, "0..8")
        for name, hi in (("speed_sigma", 100.0), ("heading_sigma", 360.0), ("accel_sigma", 100.0),
                         ("yaw_rate_sigma", 10.0), ("min_distance", 1000.0), ("lane_heading_sigma", 360.0)):
            v = getattr(self, name)
            _check(0 <= v <= hi, f"ghosts.{name}", v, f"0..{hi:g}")
        _check(self.context_range > 0, "ghosts.context_range", self.context_range, "> 0 m")
        _check(self.ahead_decel > 0, "ghosts.ahead_decel", self.ahead_decel, "> 0 m/s^2")
        _check_mix("ghosts.placements", self.placements, PLACEMENTS)
        _check_mix("ghosts.kinds", self.kinds, GHOST_KINDS)


def _check_mix(what: str, mix: tuple[tuple[str, float], ...], allowed: tuple[str, ...]) -> None:
    _check(len(mix) > 0, what, mix, f"a non-empty list of [name, weight] with names in {list(allowed)}")
    for item in mix:
        _check(len(item) == 2, what, item, "[name, weight] pairs")
        name, weight = item
        _check(name in allowed, what, name, ", ".join(allowed))
        _check(float(weight) >= 0, f"{what} weight of {name}", weight, ">= 0")
    _check(sum(float(w) for _, w in mix) > 0, f"{what} weights", mix, "a positive sum")


@dataclass(frozen=True)
class RasterConfig:
    """The ego-centred BEV c_i: ego at the centre, heading up."""

    size: int = 64  # [px] height = width
    meters_per_pixel: float = 1.25  # [m/px] default: 64 px cover +-40 m, the observation range
    vehicle_length: float = 4.6  # [m] footprint drawn for every vehicle (SUMO's length if known)
    vehicle_width: float = 1.9  # [m]
    trajectory_thickness: int = 1  # [px] of the red history line of agent i in c_i
    vehicles: str = "agents"  # which vehicles the BEV draws: agents (the sample's agents and ghosts: the
    #                           perceived object list of the paper's Fig. 1) | all (every real vehicle in view)

    def __post_init__(self) -> None:
        _check(self.vehicles in BEV_VEHICLES, "raster.vehicles", self.vehicles, ", ".join(BEV_VEHICLES))
        _check(self.size >= 16, "raster.size", self.size, ">= 16 px")
        _check(self.size <= 1024, "raster.size", self.size, "<= 1024 px")
        _check(0.01 <= self.meters_per_pixel <= 10, "raster.meters_per_pixel", self.meters_per_pixel, "0.01..10 m/px")
        _check(0 < self.vehicle_length <= 30, "raster.vehicle_length", self.vehicle_length, "> 0 and <= 30 m")
        _check(0 < self.vehicle_width <= 10, "raster.vehicle_width", self.vehicle_width, "> 0 and <= 10 m")
        _check(1 <= self.trajectory_thickness <= 8, "raster.trajectory_thickness",
               self.trajectory_thickness, "1..8 px")


@dataclass(frozen=True)
class SplitConfig:
    """One split: which SUMO seeds make it and how many samples each (n_normal, n_ghost) gets."""

    name: str = "train"  # train | eval
    seeds: tuple[int, ...] = (1,)  # one SUMO run (a job) per seed; disjoint across splits
    n_normal: tuple[int, ...] = (3,)  # N_v values, one partition each
    n_ghost: tuple[int, ...] = (0, 1, 2)  # N_g values, one partition each
    samples_per_partition: int = 100  # [samples] per (n_normal, n_ghost) partition

    def __post_init__(self) -> None:
        _check(self.name in SPLITS, "split.name", self.name, ", ".join(SPLITS))
        _check(len(self.seeds) > 0, f"splits.{self.name}.seeds", self.seeds, "at least one seed")
        _check(len(set(self.seeds)) == len(self.seeds), f"splits.{self.name}.seeds", self.seeds,
               "distinct seeds")
        for s in self.seeds:
            _check(isinstance(s, int) and 0 <= s <= MAX_SEED, f"splits.{self.name}.seeds", s, "0..2^31-1")
        _check(len(self.n_normal) > 0, f"splits.{self.name}.n_normal", self.n_normal, "non-empty")
        _check(len(self.n_ghost) > 0, f"splits.{self.name}.n_ghost", self.n_ghost, "non-empty")
        for field_name in ("n_normal", "n_ghost"):
            values = getattr(self, field_name)
            _check(len(set(values)) == len(values), f"splits.{self.name}.{field_name}", list(values),
                   "each value once (a repeated value would be one partition)")
        for k in self.n_normal:
            _check(1 <= k <= 12, f"splits.{self.name}.n_normal", k, "1..12")
        _check(self.samples_per_partition >= 1, f"splits.{self.name}.samples_per_partition",
               self.samples_per_partition, ">= 1")

    @property
    def partitions(self) -> list[tuple[int, int]]:
        """All (n_normal, n_ghost) pairs of this split, sorted."""
        return sorted((k, g) for k in set(self.n_normal) for g in set(self.n_ghost))


@dataclass(frozen=True)
class RolloutConfig:
    """Who drives the egos while the dataset is recorded: the expert (the default, a dataset of the expert's
    own states), or DAgger's mixture of a trained policy and the expert (``rlrn-train dagger``, Ross et al.
    2011: :class:`rlrn_data.drivers.MixtureDriver`). The labels are the expert's either way; only the
    states differ. Left out of ``to_dict`` while it is the default, so no earlier fingerprint changes."""

    run: str = ""  # the policy's run folder ("" = the expert drives)
    checkpoint: str = ""  # sha256 of the run's best checkpoint: the fingerprint names the weights, not the path
    round: int = 0  # [rounds] DAgger's round (1, 2, ...)
    beta: float = 1.0  # [-] probability that the expert drives an ego for one segment
    segment: float = 4.0  # [s] the mixture draws who drives each ego once per segment
    neighbours: int = 3  # [vehicles] real neighbours the policy sees (its training N_v)
    sample_interval: float = 0.0  # [s] a regular scene every this per ego in the rollouts (0: the dataset's
    #                               sampling.sample_interval); the critical states as critical_interval says. A
    #                               longer one drives the policy longer for the same rows (left out of to_dict while 0)
    critical_interval: float = 0.0  # [s] a critical scene every this per ego while its expert brakes hard, in the
    #                                 rollouts (0: the dataset's sampling.critical_every history intervals). A longer
    #                                 one takes fewer rows of the brake states (left out of to_dict while 0)
    ghosts: str = "none"  # the ghosts of the rollouts (ROLLOUT_GHOSTS): "none", the policy drives on clean rows and
    #                       every row's ghosts are drawn as the dataset draws them; "tracks", every ego meets the
    #                       closed loop's persistent ghost tracks (rlrn_data.ghost_tracks, the loop's defaults), the
    #                       policy drives with them in view, and a row with N_g ghosts holds up to N_g of those in
    #                       view first, oldest first (the rest drawn). Left out of to_dict while "none", as are:
    ghost_rate: float = 0.2  # [1/s] with "tracks": ghost births per ego and second (the loop's ghosts.rate)
    ghost_life: float = 2.0  # [s] with "tracks": median ghost lifetime (the loop's ghosts.lifetime_median)
    ghost_life_sigma: float = 0.5  # [-] with "tracks": std of the lifetime's logarithm (ghosts.lifetime_sigma)
    ghost_max_alive: int = 2  # [ghosts] with "tracks": per ego at once (ghosts.max_alive)

    def __post_init__(self) -> None:
        _check(bool(self.run) == bool(self.checkpoint), "rollout.checkpoint", self.checkpoint,
               "the sha256 of rollout.run's checkpoint, given with rollout.run (both empty: the expert drives)")
        _check(0 <= self.round <= MAX_ROUNDS, "rollout.round", self.round, f"0..{MAX_ROUNDS}")
        _check(0.0 <= self.beta <= 1.0, "rollout.beta", self.beta, "[0, 1]")
        _check(0.0 < self.segment < 1e6, "rollout.segment", self.segment, "> 0 s, finite")
        _check(0 <= self.neighbours <= MAX_AGENTS - 1, "rollout.neighbours", self.neighbours, f"0..{MAX_AGENTS - 1}")
        _check(isinstance(self.sample_interval, (int, float)) and 0.0 <= self.sample_interval <= MAX_SAMPLE_INTERVAL,
               "rollout.sample_interval", self.sample_interval, f"0 (the dataset's) or up to {MAX_SAMPLE_INTERVAL:g} s")
        _check(not self.sample_interval or bool(self.run), "rollout.sample_interval", self.sample_interval,
               "0 in a dataset of the expert's own states (it is the rollouts' own; set sampling.sample_interval)")
        _check(isinstance(self.critical_interval, (int, float)) and 0.0 <= self.critical_interval <= MAX_SAMPLE_INTERVAL,
               "rollout.critical_interval", self.critical_interval,
               f"0 (the dataset's) or up to {MAX_SAMPLE_INTERVAL:g} s")
        _check(not self.critical_interval or bool(self.run), "rollout.critical_interval", self.critical_interval,
               "0 in a dataset of the expert's own states (it is the rollouts' own; set sampling.critical_every)")
        _check(self.ghosts in ROLLOUT_GHOSTS, "rollout.ghosts", self.ghosts, " or ".join(ROLLOUT_GHOSTS))
        _check(self.ghosts == "none" or bool(self.run), "rollout.ghosts", self.ghosts,
               "\"none\" in a dataset of the expert's own states (ghost tracks are the rollouts' own)")
        _check(_finite(self.ghost_rate) and 0 < self.ghost_rate < 1e6, "rollout.ghost_rate", self.ghost_rate,
               "> 0 per s, finite")
        _check(_finite(self.ghost_life) and 0 < self.ghost_life < 1e6, "rollout.ghost_life", self.ghost_life,
               "> 0 s, finite")
        _check(_finite(self.ghost_life_sigma) and 0 <= self.ghost_life_sigma < 10, "rollout.ghost_life_sigma",
               self.ghost_life_sigma, "[0, 10)")
        _check(isinstance(self.ghost_max_alive, int) and not isinstance(self.ghost_max_alive, bool)
               and self.ghost_max_alive >= 1, "rollout.ghost_max_alive", self.ghost_max_alive, "an integer >= 1")


MAX_ROUNDS = 20  # DAgger rounds
ROLLOUT_GHOSTS = ("none", "tracks")  # rollout.ghosts
ROLLOUT_GHOST_TRACKS = ("ghost_rate", "ghost_life", "ghost_life_sigma", "ghost_max_alive")  # its tracks' settings
MAX_SAMPLE_INTERVAL = 600.0  # [s] between two regular scenes of one ego in a rollout


@dataclass(frozen=True)
class PerturbConfig:
    """Noise in the expert's own driving while it records (DART, Laskey et al. 2017; the noise injection
    of Codevilla et al. 2018): per ego and segment of ``segment`` seconds, with probability ``share``, the
    ego applies only ``brake_scale`` of the expert's brake (a driver who reacts late) and the expert's
    throttle; the rows' labels stay the expert's own command. An expert that keeps a time gap has a car
    close ahead only in slow traffic; a perturbed ego also closes in on cars at speed, the states a
    policy drives into, and its rows hold what the expert does there. Only the jobs of ``splits`` (the
    train split) are perturbed: the eval split stays the expert's own states, the paper's benchmark. Off by
    default (``share`` 0), and left out of ``to_dict`` while it is (whatever its other settings), so no
    earlier fingerprint changes."""

    share: float = 0.0  # [-] probability that an ego's segment is perturbed (0: the expert drives as it decides)
    segment: float = 2.0  # [s] an ego's perturbation is drawn once per segment
    brake_scale: float = 0.5  # [-] share of the expert's brake that a perturbed ego applies
    splits: tuple[str, ...] = ("train",)  # the splits whose jobs are perturbed

    def __post_init__(self) -> None:
        _check(isinstance(self.share, (int, float)) and 0.0 <= self.share <= 1.0, "perturb.share", self.share, "[0, 1]")
        _check(isinstance(self.segment, (int, float)) and 0.0 < self.segment < 1e6, "perturb.segment", self.segment,
               "(0, 1e6) s")
        _check(isinstance(self.brake_scale, (int, float)) and 0.0 <= self.brake_scale < 1.0, "perturb.brake_scale",
               self.brake_scale, "[0, 1): 1 would be no perturbation")
        _check(isinstance(self.splits, tuple) and all(isinstance(x, str) for x in self.splits)
               and len(set(self.splits)) == len(self.splits) and (len(self.splits) > 0 or not self.share),
               "perturb.splits", list(self.splits), "a list of split names, each once, at least one")


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that changes a dataset's content; its hash names the dataset."""

    name: str = "default"
    sim: SimConfig = field(default_factory=SimConfig)
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    labels: LabelConfig = field(default_factory=LabelConfig)
    ghosts: GhostConfig = field(default_factory=GhostConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    events: EventConfig = field(default_factory=EventConfig)
    raster: RasterConfig = field(default_factory=RasterConfig)
    splits: tuple[SplitConfig, ...] = (SplitConfig(),)
    shard_rows: int = 2048  # [rows] per Parquet row group / at most per shard file
    rollout: RolloutConfig = field(default_factory=RolloutConfig)  # who drives while recording (default: the expert)
    perturb: PerturbConfig = field(default_factory=PerturbConfig)  # noise in the expert's driving (default: none)

    def __post_init__(self) -> None:
        _check(isinstance(self.name, str) and 0 < len(self.name) <= MAX_NAME_CHARS and self.name.isprintable()
               and "`" not in self.name, "name", self.name,
               f"1..{MAX_NAME_CHARS} printable characters, no newline or other control character and no backtick "
               f"(the name goes into the card's YAML and markdown)")
        names = [s.name for s in self.splits]
        _check(len(names) > 0, "splits", names, "at least one split (a dataset of no samples is refused)")
        _check(len(names) == len(set(names)), "splits", names, "each split name once")
        seen: dict[int, str] = {}
        for s in self.splits:
            for seed in s.seeds:
                _check(seed not in seen, f"splits.{s.name}.seeds", seed,
                       f"seeds disjoint from split {seen.get(seed)!r} (adjacent steps are near-duplicates)")
                seen[seed] = s.name
            for g in s.n_ghost:
                _check(0 <= g <= self.ghosts.max_ghosts, f"splits.{s.name}.n_ghost", g,
                       f"0..ghosts.max_ghosts = {self.ghosts.max_ghosts}")
            for k in s.n_normal:
                for g in s.n_ghost:
                    _check(1 + k + g <= MAX_AGENTS, f"splits.{s.name}: 1 + n_normal + n_ghost",
                           1 + k + g, f"<= {MAX_AGENTS}")
        _check(not (self.rollout.run and self.perturb.share), "perturb.share", self.perturb.share,
               "0 in a dataset of a policy's rollouts (rollout.run is set: the mixture drives, not the expert)")
        for name in self.perturb.splits if self.perturb.share else ():
            _check(name in names, "perturb.splits", list(self.perturb.splits), f"names of this dataset's splits {names}")
        steps = self.sampling.history_interval / self.sim.step_length
        _check(abs(steps - round(steps)) < 1e-6 and round(steps) >= 1, "sampling.history_interval",
               self.sampling.history_interval, f"a positive multiple of sim.step_length = {self.sim.step_length}")
        intervals = [("sampling.sample_interval", self.sampling.sample_interval)]
        for name in ("sample_interval", "critical_interval"):  # the rollouts' own schedule obeys the same grid
            if getattr(self.rollout, name):
                intervals.append((f"rollout.{name}", getattr(self.rollout, name)))
        for name, value in intervals:
            steps = value / self.sim.step_length
            _check(abs(steps - round(steps)) < 1e-6 and round(steps) >= 1, name, value,
                   f"a positive multiple of sim.step_length = {self.sim.step_length}")
            ratio = value / self.sampling.history_interval
            _check(abs(ratio - round(ratio)) < 1e-6, name, value,
                   f"a multiple of sampling.history_interval = {self.sampling.history_interval} "
                   f"(a scene's time t must be a recorded state)")
        if self.rollout.critical_interval:  # a critical scene at a regular scene's time is that scene
            _check(self.rollout.critical_interval < self.scene_interval - 1e-9, "rollout.critical_interval",
                   self.rollout.critical_interval, f"shorter than the rollouts' regular interval of "
                   f"{self.scene_interval:g} s (rollout.sample_interval, else sampling.sample_interval)")
        _check(1 <= self.shard_rows <= 1_000_000, "shard_rows", self.shard_rows, "1..1000000")
        e = self.expert
        _check(e.accel_window < self.sampling.history_len, "expert.accel_window", e.accel_window,
               f"< sampling.history_len = {self.sampling.history_len} (the accelerations come from the histories)")
        _check(e.path_points >= self.sampling.route_points, "expert.path_points", e.path_points,
               f">= sampling.route_points = {self.sampling.route_points} (the route is the path's first points)")
        need = float(e.lookahead(e.max_speed, e.max_speed)) + 10.0
        have = e.path_points * self.sampling.route_spacing
        _check(have >= need, "expert.path_points", e.path_points,
               f">= {math.ceil(need / self.sampling.route_spacing)}: the path ({have:g} m at sampling.route_spacing = "
               f"{self.sampling.route_spacing:g} m) must reach the stopping distance at expert.max_speed plus 10 m "
               f"({need:.0f} m)")

    # -- derived quantities ---------------------------------------------------------------
    @property
    def history_stride(self) -> int:
        """SUMO steps between two recorded history states."""
        return int(round(self.sampling.history_interval / self.sim.step_length))

    @property
    def critical_stride(self) -> int:
        """SUMO steps between two critical scenes of one ego (0: no critical sampling): the rollouts' own
        (``rollout.critical_interval``) where it is set, else ``sampling.critical_every`` history intervals."""
        if self.rollout.critical_interval:
            return int(round(self.rollout.critical_interval / self.sim.step_length))
        return self.sampling.critical_every * self.history_stride

    @property
    def critical_interval(self) -> float:
        """[s] between two critical scenes of one ego (0: no critical sampling; :attr:`critical_stride`)."""
        return round(self.critical_stride * self.sim.step_length, 9)

    @property
    def scene_interval(self) -> float:
        """[s] between two regular scenes of one ego: the rollouts' own (``rollout.sample_interval``) where
        it is set, else ``sampling.sample_interval``."""
        return self.rollout.sample_interval or self.sampling.sample_interval

    @property
    def sample_stride(self) -> int:
        """SUMO steps between two regular scenes of one ego (:attr:`scene_interval`)."""
        return int(round(self.scene_interval / self.sim.step_length))

    def split(self, name: str) -> SplitConfig:
        for s in self.splits:
            if s.name == name:
                return s
        raise ConfigError(f"split {name!r} is not in this dataset (has: {', '.join(s.name for s in self.splits)})")

    # -- (de)serialisation: the project's one config toolkit (rlrn_common.settings) ---------
    def to_dict(self) -> dict[str, Any]:
        d = settings.to_dict(self)
        if self.rollout == RolloutConfig():  # the expert's own states: as before the section existed
            d.pop("rollout")
        else:
            for name in ("sample_interval", "critical_interval"):  # the dataset's schedule: as before the setting
                if not getattr(self.rollout, name):
                    d["rollout"].pop(name)
            if self.rollout.ghosts == "none":  # clean rollouts: as before the setting
                for name in ("ghosts", *ROLLOUT_GHOST_TRACKS):
                    d["rollout"].pop(name)
        if not self.perturb.share:  # the expert unperturbed, whatever the other settings: as before the section
            d.pop("perturb")
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "DatasetConfig":
        with settings.catching(ConfigError):
            return settings.from_dict(cls, data, "config")

    def fingerprint(self, content_version: int = CONTENT_VERSION) -> str:
        """sha256 (16 hex digits) of every content-changing setting and the generator's version (of the
        version that made a dataset, to check its manifest)."""
        return settings.settings_hash({"config": self.to_dict(), "content_version": content_version})

    def with_overrides(self, overrides: Mapping[str, Any]) -> "DatasetConfig":
        """A copy with dotted keys replaced, e.g. ``{"sampling.obs_range": 50}``;
        ``splits.<name>.<field>`` addresses one split by its name."""
        with settings.catching(ConfigError):
            return settings.with_overrides(self, overrides, "config")


# -- presets ----------------------------------------------------------------------------------

_MIXED_PLACEMENTS = (("uniform", 0.4), ("lane", 0.3), ("ahead", 0.3))
_MIXED_KINDS = (("phantom", 0.8), ("displaced", 0.2))

PRESETS: dict[str, DatasetConfig] = {
    # seconds: the test fixture scenario, every placement and kind exercised
    "tiny": DatasetConfig(
        name="tiny",
        sim=SimConfig(scenario="tiny", warmup=20.0, expert_from=10.0, max_sim_time=600.0),
        raster=RasterConfig(size=32, meters_per_pixel=2.5),
        ghosts=GhostConfig(placements=_MIXED_PLACEMENTS, kinds=_MIXED_KINDS),
        events=EventConfig(brake_rate=0.05, cut_in_rate=0.1),  # a 40 s job still meets braking leaders and cut-ins
        splits=(
            SplitConfig("train", seeds=(1,), n_normal=(3,), n_ghost=(0, 1, 2), samples_per_partition=24),
            SplitConfig("eval", seeds=(1001,), n_normal=(1, 3), n_ghost=(0, 1, 2), samples_per_partition=8),
        ),
        shard_rows=16,
    ),
    # the demo: the paper's 8,000 clean training samples (with 2,000 a clean-trained model barely learns to
    # use its neighbours, so ghosts cannot fool it), the paper's 1,000 eval samples per partition from two seeds,
    # a placement mix with `ahead` ghosts
    "default": DatasetConfig(
        name="default",
        ghosts=GhostConfig(placements=_MIXED_PLACEMENTS, kinds=_MIXED_KINDS),
        splits=(
            SplitConfig("train", seeds=(1, 2, 3, 4), n_normal=(3,), n_ghost=(0, 1, 2), samples_per_partition=8000),
            SplitConfig("eval", seeds=(1001, 1002), n_normal=(1, 2, 3, 4, 5, 6), n_ghost=(0, 1, 2),
                        samples_per_partition=1000),  # as the paper: a mAcc interval of about +-0.02
        ),
    ),
    # the paper, V-A: train N_v = 3 x N_g in {0,1,2}, 8,000 each; eval N_v 1..6 x N_g 0..2, 1,000 each
    "paper": DatasetConfig(
        name="paper",
        splits=(
            SplitConfig("train", seeds=tuple(range(1, 9)), n_normal=(3,), n_ghost=(0, 1, 2),
                        samples_per_partition=8000),
            SplitConfig("eval", seeds=(1001, 1002, 1003, 1004), n_normal=(1, 2, 3, 4, 5, 6),
                        n_ghost=(0, 1, 2), samples_per_partition=1000),
        ),
    ),
}


def get_preset(name: str) -> DatasetConfig:
    """The named preset; an unknown name lists the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})") from None


MAX_CONFIG_BYTES = 16 * 2**20  # a --config file: settings, KiB in practice


def load_config(preset: str = "default", config_file: str | None = None,
                overrides: Mapping[str, Any] | None = None) -> DatasetConfig:
    """Preset, then a JSON file of settings on top (a partial config), then dotted overrides."""
    cfg = get_preset(preset)
    if config_file is not None:
        data = read_json(config_file, lambda m: ConfigError(f"cannot read config {m}"), MAX_CONFIG_BYTES)
        if not isinstance(data, dict):
            raise ConfigError(f"{config_file}: must hold a JSON object")
        splits = data.get("splits")
        if isinstance(splits, list):
            left_out = [s.name for s in cfg.splits
                        if s.name not in {x.get("name") for x in splits if isinstance(x, dict)}]
            if left_out:
                raise ConfigError(
                    f"{config_file}: its 'splits' list leaves out the preset's {' and '.join(left_out)} split, which "
                    f"would drop it; to change a split give only what changes, by name, e.g. \"splits\": "
                    f"{{\"{cfg.splits[0].name}\": {{\"samples_per_partition\": 100}}}}, or list every split you want")
        cfg = cfg.with_overrides(settings.flatten(data))
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return cfg

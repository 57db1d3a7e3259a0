"""Seeded random scenarios for the benchmark's Monte Carlo suite (pure Python, no rclpy).

``generate_scenario(seed)`` builds a scenario document (the YAML format of INTERFACE.md) and
validates it with :func:`deepc_avoidance.sim.scenario.parse_scenario`, so the result is the same
:class:`~deepc_avoidance.sim.scenario.Scenario` object a scenario file gives. The same seed gives
the identical scenario (numpy ``default_rng(seed)``, every value rounded to 1 mm, 1 mm/s or
1 mrad, so the document also survives a YAML round trip unchanged). Scenario ``i`` of a suite
``generate_suite(n, seed)`` is ``generate_scenario(seed + i)``, named ``random_<seed + i>``:
a failing run is reproduced by ``benchmark --random 1 --seed <seed + i>``.

What a scenario contains (ENU world frame, SI units):

* the vehicle at the origin, the goal 350-550 m away in a random direction, the vehicle heading
  toward the goal +-0.3 rad; DeepC values (L = 5.8 m, 2 m/s, 0.1 rad/s);
* 2-8 obstacles in a corridor of +-70 m around the start-goal line: circles (radius 4-20 m) and
  ellipses (a 8-35 m, b 3 m-0.8 a, any orientation); about one in four is placed next to an
  earlier one so that their safety zones overlap (merged zones, §2.6); about one in four moves
  at 0.1 m/s to just under half the cruise speed;
* in half of the scenarios a sea current of up to 0.3 m/s, in some of those time-varying;
* the sonar of INTERFACE.md (150 m, 120 deg, 2 Hz), in some scenarios with position noise
  (0.5 m) or dropouts (10 %).

Traps (``generate_trap_scenario(seed)``, ``benchmark --random N --traps``, names ``trap_<seed>``):
a dead end across the route, the goal 80-160 m beyond its closed end, the vehicle heading for
it. Two kinds, drawn evenly:

* a U of three walls (ellipses 4-8 m thick) opening toward the vehicle: side walls 80-220 m
  deep, back wall 100-200 m wide, corner gaps 0-8 m (always narrower than the safety zones
  allow), its axis within +-30 m of the start-goal line, the mouth 150-250 m from the start;
* a cup of touching rocks (radius 6-12 m) on an arc of radius 60-110 m, 100-160 deg wide;

with the sonar range drawn from 70-150 m (a short sonar sees the dead end only from inside)
and in one scenario in three a sea current up to 0.2 m/s. Start and goal are checked clear of
every zone as below.

Currents (``generate_current_scenario(seed)``, ``benchmark --random N --currents``, names
``current_<seed>``; the flyability suite of issue 18, flown at ``--vehicle-turn-rate 0.5``): the
ordinary scenario's layout with a sea current in every scenario, 0.05-0.5 m/s (a quarter of the
cruise speed) in any direction, time-varying in three in ten with its peak within 0.5 m/s, and
ellipses no longer than 4:1 (b from a / 4 to 0.8 a).

Feasible by construction (checked; candidates that fail are drawn again, deterministically):

* start and goal stay outside every safety zone over the whole run: for every obstacle and every
  t in [0, max_time], the distance from start and goal to the obstacle's centre is at least
  ``(a + n L) (1 + 2 v_rel) + FEASIBILITY_BUFFER_M``, the bounding circle of the safety zone
  after the deformation by the resulting speed (eqs. 6-9 stretch the zone by (1 + v_rel) and
  shift it by up to (a + n L) v_rel); for a mover this is the closest approach of its whole
  track segment. This also keeps movers from crossing the start and goal zones;
* merged zones: the guidance's own zone builder (``Guidance.goal_in_zone``, methods
  ``geometric`` and ``geometric_2005``) is asked at t = 0 and every ``CHECK_PERIOD_S`` whether
  the start or the goal lies in any zone; if so, the obstacle added last is dropped and the check
  repeated;
* movers are slower than half the cruise speed (a vehicle at cruise speed can always get away).
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from deepc_avoidance.guidance import Guidance
from deepc_avoidance.sim.scenario import parse_scenario, Scenario
from deepc_avoidance.types import GuidanceParams, Obstacle
import numpy as np

VEHICLE_LENGTH_M = 5.8
"""L of DeepC (paper Table 1) [m]."""

SAFETY_FACTOR = 2.0
"""n of the safety zone (§2.1): zone = obstacle + n L."""

CRUISE_SPEED_MPS = 2.0
"""Cruise speed of the generated vehicle [m/s]."""

MAX_TURN_RATE_RADPS = 0.1
"""Turn-rate limit of the generated vehicle [rad/s] (DeepC-like)."""

MAX_MOVER_SPEED_FRACTION = 0.45
"""Movers are slower than this fraction of the cruise speed (< 1/2)."""

MAX_CURRENT_MPS = 0.3
"""Largest sea current [m/s]."""

FEASIBILITY_BUFFER_M = 15.0
"""Extra distance between start/goal and the bounding circle of every deformed zone [m]."""

CHECK_PERIOD_S = 20.0
"""Period of the merged-zone check of start and goal over the run [s]."""

CORRIDOR_HALF_WIDTH_M = 70.0
"""Obstacles are placed within this lateral distance of the start-goal line [m]."""

MAX_DRAWS = 60
"""Candidate draws per obstacle before it is given up."""


def _r(value: float, digits: int = 3) -> float:
    """Round to ``digits`` decimals (a plain float, exact in YAML)."""
    return float(round(float(value), digits))


def _segment_point_distance(p0: np.ndarray, p1: np.ndarray, q: np.ndarray) -> float:
    """Return the distance [m] from point q to the segment p0-p1."""
    d = p1 - p0
    dd = float(d @ d)
    t = 0.0 if dd < 1e-12 else min(1.0, max(0.0, float((q - p0) @ d) / dd))
    return float(np.linalg.norm(p0 + t * d - q))


def zone_bound_m(obstacle: Dict[str, Any], current_xy: Tuple[float, float],
                 cruise_speed_mps: float = CRUISE_SPEED_MPS,
                 margin_m: float = SAFETY_FACTOR * VEHICLE_LENGTH_M) -> float:
    """
    Return a radius around the obstacle's centre that contains its deformed safety zone [m].

    Args:
        obstacle: scenario obstacle mapping (``radius`` or ``a``/``b``, optional ``vx``/``vy``).
        current_xy: sea current (vx, vy) [m/s]; the peak of a time-varying current.
        cruise_speed_mps: v_cruise of eq. (8) [m/s].
        margin_m: n L [m].

    Returns:
        (a + n L) (1 + 2 v_rel): stretch (1 + v_rel) of eq. (7) plus the shift of eq. (9).
    """
    a = float(obstacle.get('radius', obstacle.get('a', 0.0)))
    v_res = (float(obstacle.get('vx', 0.0)) - current_xy[0],
             float(obstacle.get('vy', 0.0)) - current_xy[1])
    v_rel = math.hypot(*v_res) / cruise_speed_mps
    return (a + margin_m) * (1.0 + 2.0 * v_rel)


def _clear_of(obstacle: Dict[str, Any], points: Sequence[np.ndarray], max_time_s: float,
              current_xy: Tuple[float, float]) -> bool:
    """Tell whether the obstacle's deformed zone stays clear of every point over the run."""
    bound = zone_bound_m(obstacle, current_xy) + FEASIBILITY_BUFFER_M
    p0 = np.array([obstacle['x'], obstacle['y']])
    p1 = p0 + max_time_s * np.array([obstacle.get('vx', 0.0), obstacle.get('vy', 0.0)])
    return all(_segment_point_distance(p0, p1, q) >= bound for q in points)


def _to_obstacles(raw: Sequence[Dict[str, Any]], t_s: float) -> List[Obstacle]:
    out = []
    for o in raw:
        vx, vy = o.get('vx', 0.0), o.get('vy', 0.0)
        x, y = o['x'] + vx * t_s, o['y'] + vy * t_s
        if 'radius' in o:
            out.append(Obstacle.circle(str(o['id']), x, y, o['radius'], vx, vy))
        else:
            out.append(Obstacle(str(o['id']), x, y, o['a'], o['b'], o['yaw'], vx, vy))
    return out


def zones_clear(raw_obstacles: Sequence[Dict[str, Any]], start_xy: Tuple[float, float],
                goal_xy: Tuple[float, float], current_xy: Tuple[float, float],
                max_time_s: float, *, max_turn_rate_radps: float = MAX_TURN_RATE_RADPS,
                methods: Sequence[str] = ('geometric', 'geometric_2005')) -> bool:
    """
    Ask the guidance's zone builder whether start and goal lie outside every zone over the run.

    Args:
        raw_obstacles: scenario obstacle mappings (with ``id``).
        start_xy, goal_xy: start and goal [m].
        current_xy: sea current [m/s] (the largest of a time-varying current).
        max_time_s: run length [s]; checked at 0, CHECK_PERIOD_S, ... and max_time_s.
        max_turn_rate_radps: the guidance's turn-rate limit (shapes ``geometric`` zones).
        methods: the methods whose zones are checked.

    Returns:
        True when neither point is in any (merged, deformed, shaped) safety zone.
    """
    if not raw_obstacles:
        return True
    movers = any(o.get('vx', 0.0) or o.get('vy', 0.0) for o in raw_obstacles)
    times = list(np.arange(0.0, max_time_s, CHECK_PERIOD_S)) + [max_time_s] if movers else [0.0]
    for method in methods:
        g = Guidance(GuidanceParams(method=method, vehicle_length_m=VEHICLE_LENGTH_M,
                                    safety_factor=SAFETY_FACTOR,
                                    cruise_speed_mps=CRUISE_SPEED_MPS,
                                    max_turn_rate_radps=max_turn_rate_radps,
                                    design_turn_rate_radps=max_turn_rate_radps))
        for t in times:
            g.set_world(_to_obstacles(raw_obstacles, float(t)), current_xy=current_xy)
            if g.goal_in_zone(goal_xy) is not None or g.goal_in_zone(start_xy) is not None:
                return False
    return True


CURRENTS_MAX_MPS = 0.5
"""Largest sea current of the currents suite [m/s]."""

CURRENTS_MAX_ASPECT = 4.0
"""Longest ellipse a / b of the currents suite."""


def _draw_shape(rng: np.random.Generator, max_aspect: Optional[float] = None) -> Dict[str, Any]:
    if rng.random() < 0.6:
        return {'radius': _r(rng.uniform(4.0, 20.0))}
    a = rng.uniform(8.0, 35.0)
    b = rng.uniform(3.0 if max_aspect is None else max(3.0, a / max_aspect), 0.8 * a)
    return {'a': _r(a), 'b': _r(b), 'yaw': _r(rng.uniform(-math.pi, math.pi))}


def _extent(obstacle: Dict[str, Any]) -> float:
    return float(obstacle.get('radius', obstacle.get('a', 0.0)))


def _draw_current(rng: np.random.Generator, always: bool = False,
                  max_mps: float = MAX_CURRENT_MPS
                  ) -> Tuple[Optional[Dict[str, float]], Tuple[float, float]]:
    """Draw the sea current of half the scenarios: (current mapping or None, peak [m/s]).

    ``always`` (the currents suite): every scenario, peak speed within ``max_mps``.
    """
    if not always and rng.random() >= 0.5:
        return None, (0.0, 0.0)
    speed = rng.uniform(0.05, max_mps)
    angle = rng.uniform(-math.pi, math.pi)
    current = {'vx': _r(speed * math.cos(angle)), 'vy': _r(speed * math.sin(angle))}
    amplitude = 0.0
    if rng.random() < 0.3:
        amplitude = _r(rng.uniform(0.1, 0.5))
        if always:
            amplitude = _r(min(amplitude, max_mps / speed - 1.0 - 1e-3))
        if amplitude > 0.0:
            current.update(amplitude=amplitude, period=_r(rng.uniform(120.0, 600.0)))
        else:
            amplitude = 0.0
    return current, (current['vx'] * (1.0 + amplitude), current['vy'] * (1.0 + amplitude))


def _draw_obstacles(rng: np.random.Generator, distance: float, u: np.ndarray, n: np.ndarray,
                    goal: Tuple[float, float], max_time: float,
                    peak_current: Tuple[float, float],
                    max_aspect: Optional[float] = None) -> List[Dict[str, Any]]:
    """Draw 2-8 obstacles clear of start and goal (see the module docstring)."""
    start = np.zeros(2)
    obstacles: List[Dict[str, Any]] = []
    for _ in range(int(rng.integers(2, 9))):
        for _draw in range(MAX_DRAWS):
            ob = _draw_shape(rng, max_aspect)
            if obstacles and rng.random() < 0.25:
                # next to an earlier obstacle: zones overlap (their gap < the two margins)
                other = obstacles[int(rng.integers(len(obstacles)))]
                gap = rng.uniform(0.2, 1.6) * SAFETY_FACTOR * VEHICLE_LENGTH_M
                ang = rng.uniform(-math.pi, math.pi)
                centre = (np.array([other['x'], other['y']]) + (_extent(other) + _extent(ob)
                          + gap) * np.array([math.cos(ang), math.sin(ang)]))
            else:
                along = rng.uniform(60.0, distance - 60.0)
                e = rng.uniform(-CORRIDOR_HALF_WIDTH_M, CORRIDOR_HALF_WIDTH_M)
                centre = start + along * u + e * n
            ob = {'id': len(obstacles) + 1, 'x': _r(centre[0]), 'y': _r(centre[1]), **ob}
            if rng.random() < 0.25:
                v = rng.uniform(0.1, MAX_MOVER_SPEED_FRACTION * CRUISE_SPEED_MPS)
                ang = rng.uniform(-math.pi, math.pi)
                ob['vx'], ob['vy'] = _r(v * math.cos(ang)), _r(v * math.sin(ang))
            if _clear_of(ob, (start, np.array(goal)), max_time, peak_current):
                obstacles.append(ob)
                break
    return obstacles


def generate_dict(seed: int, *, currents: bool = False) -> Dict[str, Any]:
    """
    Return the scenario document (YAML-ready mapping) of ``seed``; see the module docstring.

    Args:
        seed: any non-negative integer; the same seed gives the identical document.
        currents: the currents suite (``current_<seed>``: a current in every scenario up to
            0.5 m/s, ellipses up to 4:1) instead of the ordinary one.

    Returns:
        A mapping in the scenario-file format of INTERFACE.md.

    Raises:
        ValueError: seed is negative or not an integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f'seed must be a non-negative integer, got {seed!r}')
    rng = np.random.default_rng([int(seed), 18] if currents else int(seed))
    max_current = CURRENTS_MAX_MPS if currents else MAX_CURRENT_MPS
    distance = rng.uniform(350.0, 550.0)                     # start-goal distance [m]
    bearing = rng.uniform(-math.pi, math.pi)                 # direction of the goal [rad]
    u = np.array([math.cos(bearing), math.sin(bearing)])     # along track
    n = np.array([-u[1], u[0]])                              # left of track
    goal = (_r(distance * u[0]), _r(distance * u[1]))
    yaw = _r(bearing + rng.uniform(-0.3, 0.3))

    if currents:
        current, peak_current = _draw_current(rng, True, CURRENTS_MAX_MPS)
    else:
        current, peak_current = _draw_current(rng)

    # max time: the track at the worst head current, doubled for detours, plus a margin
    max_time = _r(math.ceil(2.0 * distance / (CRUISE_SPEED_MPS - max_current * 1.5)
                            / 10.0) * 10.0 + 120.0)
    sonar = {'range': 150.0, 'fov_deg': 120.0, 'rate_hz': 2.0,
             'noise_std': 0.5 if rng.random() < 0.25 else 0.0,
             'dropout': 0.1 if rng.random() < 0.25 else 0.0}

    obstacles = _draw_obstacles(rng, distance, u, n, goal, max_time, peak_current,
                                CURRENTS_MAX_ASPECT if currents else None)
    while obstacles and not zones_clear(obstacles, (0.0, 0.0), (goal[0], goal[1]),
                                        peak_current, max_time):
        obstacles.pop()

    kind = 'current' if currents else 'random'
    doc: Dict[str, Any] = {
        'name': f'{kind}_{int(seed)}',
        'description': (f'scenario_gen {"currents " if currents else ""}seed {int(seed)}: '
                        f'{len(obstacles)} obstacles'),
        'vehicle': {'x': 0.0, 'y': 0.0, 'yaw': yaw, 'length': VEHICLE_LENGTH_M,
                    'cruise_speed': CRUISE_SPEED_MPS, 'max_turn_rate': MAX_TURN_RATE_RADPS},
        'goal': {'x': goal[0], 'y': goal[1]},
        'obstacles': obstacles,
        'sonar': sonar,
        'max_time': max_time,
    }
    if current is not None:
        doc['current'] = current
    return doc


def _trap_walls(rng: np.random.Generator, mouth: np.ndarray, u: np.ndarray, n: np.ndarray
                ) -> Tuple[List[Dict[str, Any]], float]:
    """Walls of a U (or rocks of a cup) opening toward -u at ``mouth``; returns (walls, depth)."""
    walls: List[Dict[str, Any]] = []
    if rng.random() < 0.5:
        depth = rng.uniform(80.0, 220.0)
        half = 0.5 * rng.uniform(100.0, 200.0)
        b = 0.5 * rng.uniform(4.0, 8.0)
        gap = rng.uniform(0.0, 8.0)
        yaw = math.atan2(u[1], u[0])
        for side in (1.0, -1.0):
            c = mouth + 0.5 * depth * u + side * (half + gap) * n
            walls.append({'x': _r(c[0]), 'y': _r(c[1]), 'a': _r(0.5 * depth), 'b': _r(b),
                          'yaw': _r(yaw)})
        c = mouth + (depth + b) * u
        walls.append({'x': _r(c[0]), 'y': _r(c[1]), 'a': _r(half), 'b': _r(b),
                      'yaw': _r(yaw + 0.5 * math.pi)})
        return walls, depth + 2.0 * b
    radius = rng.uniform(6.0, 12.0)
    arc = rng.uniform(60.0, 110.0)
    width = math.radians(rng.uniform(100.0, 160.0))
    step = 2.0 * math.asin(min(1.0, radius / arc))          # touching neighbours
    centre = mouth + arc * math.cos(0.5 * width) * (-u) + 0.0 * n
    count = int(width / step) + 1
    for k in range(count):
        phi = -0.5 * width + k * width / max(count - 1, 1)
        c = centre + arc * (math.cos(phi) * u + math.sin(phi) * n)
        walls.append({'x': _r(c[0]), 'y': _r(c[1]), 'radius': _r(radius)})
    return walls, arc * (1.0 - math.cos(0.5 * width)) + radius


def generate_trap_dict(seed: int) -> Dict[str, Any]:
    """Return the trap scenario document of ``seed`` (see the module docstring).

    Raises:
        ValueError: seed is negative or not an integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f'seed must be a non-negative integer, got {seed!r}')
    rng = np.random.default_rng([int(seed), 19])
    bearing = rng.uniform(-math.pi, math.pi)
    u = np.array([math.cos(bearing), math.sin(bearing)])
    n = np.array([-u[1], u[0]])
    mouth = rng.uniform(150.0, 250.0) * u + rng.uniform(-30.0, 30.0) * n
    walls, depth = _trap_walls(rng, mouth, u, n)
    along = float(mouth @ u) + depth + rng.uniform(80.0, 160.0)
    goal = (_r(along * u[0]), _r(along * u[1]))
    current: Optional[Dict[str, float]] = None
    peak = (0.0, 0.0)
    if rng.random() < 1.0 / 3.0:
        speed, angle = rng.uniform(0.05, 0.2), rng.uniform(-math.pi, math.pi)
        current = {'vx': _r(speed * math.cos(angle)), 'vy': _r(speed * math.sin(angle))}
        peak = (current['vx'], current['vy'])
    max_time = _r(math.ceil(4.0 * along / (CRUISE_SPEED_MPS - 0.3) / 10.0) * 10.0 + 300.0)
    obstacles = [{'id': k + 1, **w} for k, w in enumerate(walls)]
    if not zones_clear(obstacles, (0.0, 0.0), goal, peak, max_time):
        goal = (_r((along + 120.0) * u[0]), _r((along + 120.0) * u[1]))
    doc: Dict[str, Any] = {
        'name': f'trap_{int(seed)}',
        'description': f'scenario_gen trap seed {int(seed)}: {len(obstacles)} walls/rocks',
        'vehicle': {'x': 0.0, 'y': 0.0, 'yaw': _r(bearing + rng.uniform(-0.2, 0.2)),
                    'length': VEHICLE_LENGTH_M, 'cruise_speed': CRUISE_SPEED_MPS,
                    'max_turn_rate': MAX_TURN_RATE_RADPS},
        'goal': {'x': goal[0], 'y': goal[1]},
        'obstacles': obstacles,
        'sonar': {'range': _r(rng.uniform(70.0, 150.0)), 'fov_deg': 120.0, 'rate_hz': 2.0},
        'max_time': max_time,
    }
    if current is not None:
        doc['current'] = current
    return doc


def generate_trap_scenario(seed: int) -> Scenario:
    """Return the validated trap scenario of ``seed`` (same seed, identical scenario)."""
    return parse_scenario(generate_trap_dict(seed), default_name=f'trap_{int(seed)}')


def generate_scenario(seed: int) -> Scenario:
    """Return the validated random scenario of ``seed`` (same seed, identical scenario)."""
    return parse_scenario(generate_dict(seed), default_name=f'random_{int(seed)}')


def generate_current_scenario(seed: int) -> Scenario:
    """Return the validated scenario of ``seed`` of the currents suite (``current_<seed>``)."""
    return parse_scenario(generate_dict(seed, currents=True), default_name=f'current_{int(seed)}')


def generate_suite(count: int, seed: int = 0, *, traps: bool = False) -> List[Scenario]:
    """
    Return ``count`` scenarios of seeds ``seed, seed + 1, ..., seed + count - 1``.

    With ``traps`` the trap generator (``generate_trap_scenario``) is used instead.

    Raises:
        ValueError: count < 0 or an invalid seed.
    """
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f'count must be a non-negative integer, got {count!r}')
    make = generate_trap_scenario if traps else generate_scenario
    return [make(int(seed) + i) for i in range(int(count))]

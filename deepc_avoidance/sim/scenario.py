"""
Scenario files (YAML): loading and validation (pure Python, no rclpy).

The format is the one of INTERFACE.md ("Scenario file"); SI units, REP-103 ENU world frame,
angles in radians unless the key says ``_deg``. Keys and defaults::

    name: str                  default: the file's stem
    description: str           default: ''
    vehicle:                   required mapping
      x, y: m                  default 0.0
      yaw: rad                 default 0.0
      length: m                default 5.8 (DeepC, paper Table 1)
      cruise_speed: m/s        default 2.0 (4 kn)
      max_turn_rate: rad/s     default 0.1
      turn_time_constant: s    default 2.0 (first-order yaw-rate response; 0 = instant)
      heading_gain: 1/s        default 0.5
    goal: {x, y}               required, m
    goal_tolerance: m          default 5.0
    current:                   optional, world frame, the velocity the water flows toward
      vx, vy: m/s              default 0.0
      amplitude: -            default 0.0, 0 <= amplitude <= 1
      period: s                default 600.0
        (time-varying current: v(t) = (vx, vy) * (1 + amplitude * sin(2 pi t / period)))
    obstacles:                 list, default [] (physical shapes, no safety margin)
      - id: int >= 0           default: 1-based position in the list; ids must be unique
        x, y: m                required (position at t = 0)
        radius: m              circle; or
        a, b: m                ellipse semi-axes along its own x / y axes (both required)
        yaw: rad               default 0.0 (orientation of the ellipse's a axis)
        vx, vy: m/s            default 0.0 (constant velocity over ground)
    sonar:                     optional
      range: m                 default 150.0
      fov_deg: deg             default 120.0 (total opening, centred on the heading), (0, 360]
      rate_hz: Hz              default 2.0
      noise_std: m             default 0.0 (Gaussian position noise per axis)
      dropout: -               default 0.0 (probability that a detection is lost), [0, 1)
      list_style: str          default add: each ping publishes ADD markers of what it sees;
                               deleteall: DELETEALL, then the complete list (what it sees and
                               what it saw within memory, re-sent unchanged), as many sonar
                               stacks publish to keep RViz free of stale markers
      memory: s                default 60.0: how long deleteall re-sends an obstacle it no
                               longer sees
      raw-scan keys (sim/beams.py; used when output is scan or both):
      output: str              default markers: obstacle markers on ``obstacles``; scan: raw
                               LaserScan on ``sonar/scan`` (sonar_obstacles makes the list);
                               both: the two
      beams: int               default 128, 1 .. 20000: beams per ping (sector) / per sweep
      range_noise_std: m       default 0.2 (Gaussian range noise per beam)
      beam_dropout: -          default 0.02, [0, 1) (probability that a beam's return is lost)
      clutter_per_scan: -      default 2.0 (mean number of false returns per ``beams`` beams)
      mode: str                default sector (all beams at once); scanning (a rotating beam
                               sweeps fov_deg in sweep_period_s; time_increment set)
      sweep_period_s: s        default 4.0 (scanning)
      mount: {x, y, yaw}       default {x: 2.5, y: 0.0, yaw: 0.0}: sonar_link on the body [m, rad]
    max_time: s                default 600.0 (simulated time)
    expect:                    optional, what a correct guidance achieves (tests, benchmark)
      reached: bool            default true
      collision: bool          default false
    faults:                    optional (an addition to the contract's format; sim/faults.py):
      seed: int                default 0, added to the run's seed
      odom:, sonar:            {drop, delay, jitter, duplicate, reorder}: loss probability
                               [0, 1), delay and uniform jitter [s], duplicate and reorder
                               probabilities [0, 1] of each link
      sonar_outages:           [{start, duration}]: no sonar message in that window [s]

Unknown keys and bad values raise :class:`ScenarioError` naming the key (``vehicle.yaw``,
``obstacles[2].radius``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from typing import Any, Dict, List, Mapping, Optional, Tuple

from deepc_avoidance.sim.faults import FaultSpec, parse_faults
from deepc_avoidance.types import Obstacle
import yaml


class ScenarioError(ValueError):
    """A scenario file is unreadable or invalid; the message names the offending key."""


@dataclass(frozen=True)
class VehicleSpec:
    """Vehicle start pose and parameters (see module docstring for units)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    length: float = 5.8
    cruise_speed: float = 2.0
    max_turn_rate: float = 0.1
    turn_time_constant: float = 2.0
    heading_gain: float = 0.5


@dataclass(frozen=True)
class CurrentSpec:
    """Uniform sea current, optionally modulated in time [m/s, world frame]."""

    vx: float = 0.0
    vy: float = 0.0
    amplitude: float = 0.0
    period: float = 600.0

    def at(self, t_s: float) -> Tuple[float, float]:
        """Return the current (vx, vy) [m/s] at simulated time t_s."""
        if self.amplitude == 0.0:
            return (self.vx, self.vy)
        k = 1.0 + self.amplitude * math.sin(2.0 * math.pi * t_s / self.period)
        return (self.vx * k, self.vy * k)


@dataclass(frozen=True)
class ObstacleSpec:
    """A physical obstacle at t = 0 (a >= b after loading; circles have a == b)."""

    obstacle_id: int
    x: float
    y: float
    a: float
    b: float
    yaw: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    @property
    def is_circle(self) -> bool:
        """Tell whether the obstacle is a circle."""
        return self.a == self.b

    def at(self, t_s: float) -> 'ObstacleSpec':
        """Return the obstacle moved with constant velocity to time t_s."""
        if self.vx == 0.0 and self.vy == 0.0:
            return self
        return ObstacleSpec(self.obstacle_id, self.x + self.vx * t_s, self.y + self.vy * t_s,
                            self.a, self.b, self.yaw, self.vx, self.vy)

    def to_obstacle(self, t_s: float = 0.0) -> Obstacle:
        """As a :class:`deepc_avoidance.types.Obstacle` (key = str(id)) at time t_s."""
        o = self.at(t_s)
        return Obstacle(str(o.obstacle_id), o.x, o.y, o.a, o.b, o.yaw, o.vx, o.vy)


@dataclass(frozen=True)
class SonarMount:
    """Pose of ``sonar_link`` in the body frame: x, y [m], yaw [rad]."""

    x: float = 2.5
    y: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class SonarSpec:
    """Forward-looking sonar (see module docstring for units)."""

    range_m: float = 150.0
    fov_deg: float = 120.0
    rate_hz: float = 2.0
    noise_std_m: float = 0.0
    dropout: float = 0.0
    list_style: str = 'add'
    memory_s: float = 60.0
    output: str = 'markers'
    beams: int = 128
    range_noise_std_m: float = 0.2
    beam_dropout: float = 0.02
    clutter_per_scan: float = 2.0
    mode: str = 'sector'
    sweep_period_s: float = 4.0
    mount: SonarMount = field(default_factory=SonarMount)


LIST_STYLES = ('add', 'deleteall')
"""Values of ``sonar.list_style``."""

SONAR_OUTPUTS = ('markers', 'scan', 'both')
"""Values of ``sonar.output``."""

SONAR_MODES = ('sector', 'scanning')
"""Values of ``sonar.mode``."""


@dataclass(frozen=True)
class Expectation:
    """What a correct guidance achieves on the scenario."""

    reached: bool = True
    collision: bool = False


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    vehicle: VehicleSpec
    goal: Tuple[float, float]
    goal_tolerance: float = 5.0
    current: CurrentSpec = field(default_factory=CurrentSpec)
    obstacles: Tuple[ObstacleSpec, ...] = ()
    sonar: SonarSpec = field(default_factory=SonarSpec)
    max_time: float = 600.0
    description: str = ''
    expect: Expectation = field(default_factory=Expectation)
    path: Optional[str] = None
    faults: FaultSpec = field(default_factory=FaultSpec)

    def obstacles_at(self, t_s: float = 0.0) -> List[Obstacle]:
        """All true obstacles at time t_s as ``Obstacle`` values (key = str(id))."""
        return [o.to_obstacle(t_s) for o in self.obstacles]


def obstacles_of(scenario: Scenario, t_s: float = 0.0) -> List[Obstacle]:
    """Return the scenario's true obstacles at time t_s as ``Obstacle`` (key = str(id))."""
    return scenario.obstacles_at(t_s)


# --------------------------------------------------------------------------- validation

def _check_keys(raw: Mapping[str, Any], allowed: Tuple[str, ...], where: str) -> None:
    for key in raw:
        if key not in allowed:
            name = f'{where}.{key}' if where else str(key)
            raise ScenarioError(f'unknown key {name!r} (allowed: {", ".join(allowed)})')


def _mapping(raw: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise ScenarioError(f'{where!r} must be a mapping, got {type(raw).__name__}')
    return raw


def _number(raw: Mapping[str, Any], key: str, where: str, default: Optional[float] = None, *,
            low: Optional[float] = None, low_open: bool = False,
            high: Optional[float] = None, high_open: bool = False) -> float:
    name = f'{where}.{key}' if where else key
    if key not in raw or raw[key] is None:
        if default is None:
            raise ScenarioError(f'missing required key {name!r}')
        return float(default)
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{name!r} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f'{name!r} must be finite, got {value!r}')
    if low is not None and (value < low or (low_open and value == low)):
        raise ScenarioError(f'{name!r} must be {">" if low_open else ">="} {low}, got {value}')
    if high is not None and (value > high or (high_open and value == high)):
        raise ScenarioError(f'{name!r} must be {"<" if high_open else "<="} {high}, got {value}')
    return value


def _bool(raw: Mapping[str, Any], key: str, where: str, default: bool) -> bool:
    if key not in raw:
        return default
    if not isinstance(raw[key], bool):
        raise ScenarioError(f'{where}.{key!s} must be true or false, got {raw[key]!r}')
    return raw[key]


_BIG_M = 1.0e6      # [m] coordinates beyond this are absurd for a reactive avoidance scenario
_BIG_V = 50.0       # [m/s]


def _vehicle(raw: Any) -> VehicleSpec:
    raw = _mapping(raw, 'vehicle')
    _check_keys(raw, ('x', 'y', 'yaw', 'length', 'cruise_speed', 'max_turn_rate',
                      'turn_time_constant', 'heading_gain'), 'vehicle')
    w = 'vehicle'
    return VehicleSpec(
        x=_number(raw, 'x', w, 0.0, low=-_BIG_M, high=_BIG_M),
        y=_number(raw, 'y', w, 0.0, low=-_BIG_M, high=_BIG_M),
        yaw=_number(raw, 'yaw', w, 0.0, low=-100.0, high=100.0),
        length=_number(raw, 'length', w, 5.8, low=0.0, low_open=True, high=1000.0),
        cruise_speed=_number(raw, 'cruise_speed', w, 2.0, low=0.0, low_open=True, high=_BIG_V),
        max_turn_rate=_number(raw, 'max_turn_rate', w, 0.1, low=0.0, low_open=True, high=10.0),
        turn_time_constant=_number(raw, 'turn_time_constant', w, 2.0, low=0.0, high=1000.0),
        heading_gain=_number(raw, 'heading_gain', w, 0.5, low=0.0, low_open=True, high=100.0),
    )


def _current(raw: Any) -> CurrentSpec:
    if raw is None:
        return CurrentSpec()
    raw = _mapping(raw, 'current')
    _check_keys(raw, ('vx', 'vy', 'amplitude', 'period'), 'current')
    w = 'current'
    return CurrentSpec(
        vx=_number(raw, 'vx', w, 0.0, low=-_BIG_V, high=_BIG_V),
        vy=_number(raw, 'vy', w, 0.0, low=-_BIG_V, high=_BIG_V),
        amplitude=_number(raw, 'amplitude', w, 0.0, low=0.0, high=1.0),
        period=_number(raw, 'period', w, 600.0, low=0.0, low_open=True, high=1.0e7),
    )


def _obstacle(raw: Any, index: int) -> ObstacleSpec:
    w = f'obstacles[{index}]'
    raw = _mapping(raw, w)
    _check_keys(raw, ('id', 'x', 'y', 'radius', 'a', 'b', 'yaw', 'vx', 'vy'), w)
    if 'id' in raw:
        oid = raw['id']
        if isinstance(oid, bool) or not isinstance(oid, int) or oid < 0 or oid > 2 ** 31 - 1:
            raise ScenarioError(f'{w}.id must be an integer in [0, 2^31), got {oid!r}')
    else:
        oid = index + 1
    size = {'low': 0.0, 'low_open': True, 'high': 1.0e5}
    if 'radius' in raw:
        if 'a' in raw or 'b' in raw:
            raise ScenarioError(f'{w}: give either radius or a and b, not both')
        a = b = _number(raw, 'radius', w, **size)
        yaw = _number(raw, 'yaw', w, 0.0, low=-100.0, high=100.0)
    elif 'a' in raw or 'b' in raw:
        a = _number(raw, 'a', w, **size)
        b = _number(raw, 'b', w, **size)
        yaw = _number(raw, 'yaw', w, 0.0, low=-100.0, high=100.0)
        if b > a:     # keep a >= b (Obstacle convention): swap and turn by 90 deg
            a, b, yaw = b, a, yaw + math.pi / 2.0
    else:
        raise ScenarioError(f'{w}: missing required key {w}.radius (or {w}.a and {w}.b)')
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    return ObstacleSpec(
        obstacle_id=oid,
        x=_number(raw, 'x', w, low=-_BIG_M, high=_BIG_M),
        y=_number(raw, 'y', w, low=-_BIG_M, high=_BIG_M),
        a=a, b=b, yaw=yaw,
        vx=_number(raw, 'vx', w, 0.0, low=-_BIG_V, high=_BIG_V),
        vy=_number(raw, 'vy', w, 0.0, low=-_BIG_V, high=_BIG_V),
    )


def _sonar(raw: Any) -> SonarSpec:
    if raw is None:
        return SonarSpec()
    raw = _mapping(raw, 'sonar')
    _check_keys(raw, ('range', 'fov_deg', 'rate_hz', 'noise_std', 'dropout', 'list_style',
                      'memory', 'output', 'beams', 'range_noise_std', 'beam_dropout',
                      'clutter_per_scan', 'mode', 'sweep_period_s', 'mount'), 'sonar')
    w = 'sonar'
    list_style = _choice(raw, 'list_style', LIST_STYLES)
    beams = raw.get('beams', 128)
    if isinstance(beams, bool) or not isinstance(beams, int) or not 1 <= beams <= 20000:
        raise ScenarioError(f"'sonar.beams' must be an integer in [1, 20000], got {beams!r}")
    mount_raw = _mapping(raw.get('mount', {}) or {}, 'sonar.mount')
    _check_keys(mount_raw, ('x', 'y', 'yaw'), 'sonar.mount')
    mount = SonarMount(x=_number(mount_raw, 'x', 'sonar.mount', 2.5, low=-1000.0, high=1000.0),
                       y=_number(mount_raw, 'y', 'sonar.mount', 0.0, low=-1000.0, high=1000.0),
                       yaw=_number(mount_raw, 'yaw', 'sonar.mount', 0.0, low=-math.pi,
                                   high=math.pi))
    return SonarSpec(
        range_m=_number(raw, 'range', w, 150.0, low=0.0, low_open=True, high=1.0e5),
        fov_deg=_number(raw, 'fov_deg', w, 120.0, low=0.0, low_open=True, high=360.0),
        rate_hz=_number(raw, 'rate_hz', w, 2.0, low=0.0, low_open=True, high=1000.0),
        noise_std_m=_number(raw, 'noise_std', w, 0.0, low=0.0, high=1000.0),
        dropout=_number(raw, 'dropout', w, 0.0, low=0.0, high=1.0, high_open=True),
        list_style=list_style,
        memory_s=_number(raw, 'memory', w, 60.0, low=0.0, low_open=True, high=1.0e6),
        output=_choice(raw, 'output', SONAR_OUTPUTS),
        beams=beams,
        range_noise_std_m=_number(raw, 'range_noise_std', w, 0.2, low=0.0, high=1000.0),
        beam_dropout=_number(raw, 'beam_dropout', w, 0.02, low=0.0, high=1.0, high_open=True),
        clutter_per_scan=_number(raw, 'clutter_per_scan', w, 2.0, low=0.0, high=10000.0),
        mode=_choice(raw, 'mode', SONAR_MODES),
        sweep_period_s=_number(raw, 'sweep_period_s', w, 4.0, low=0.0, low_open=True,
                               high=3600.0),
        mount=mount,
    )


def _choice(raw: Mapping[str, Any], key: str, choices: Tuple[str, ...]) -> str:
    """Return ``sonar.<key>`` (default: the first choice), one of ``choices``."""
    value = raw.get(key, choices[0])
    if value not in choices:
        raise ScenarioError(f'sonar.{key} must be one of {", ".join(choices)} (got {value!r})')
    return value


def _expect(raw: Any) -> Expectation:
    if raw is None:
        return Expectation()
    raw = _mapping(raw, 'expect')
    _check_keys(raw, ('reached', 'collision'), 'expect')
    return Expectation(reached=_bool(raw, 'reached', 'expect', True),
                       collision=_bool(raw, 'collision', 'expect', False))


_TOP_KEYS = ('name', 'description', 'vehicle', 'goal', 'goal_tolerance', 'current',
             'obstacles', 'sonar', 'max_time', 'expect', 'faults')


def parse_scenario(raw: Any, *, default_name: str = 'scenario',
                   path: Optional[str] = None) -> Scenario:
    """
    Validate a scenario given as a parsed YAML document.

    :param raw: the document (a mapping).
    :param default_name: name used when the document has no ``name``.
    :param path: file it came from (kept for messages and tools).

    :return: The validated :class:`Scenario`.

    :raises ScenarioError: unknown keys, missing required keys, bad values (message names the key).
    """
    raw = _mapping(raw, 'scenario')
    _check_keys(raw, _TOP_KEYS, '')
    name = raw.get('name', default_name)
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"'name' must be a non-empty string, got {name!r}")
    description = raw.get('description', '')
    if not isinstance(description, str):
        raise ScenarioError(f"'description' must be a string, got {description!r}")
    if 'vehicle' not in raw:
        raise ScenarioError("missing required key 'vehicle'")
    if 'goal' not in raw:
        raise ScenarioError("missing required key 'goal'")
    goal_raw = _mapping(raw['goal'], 'goal')
    _check_keys(goal_raw, ('x', 'y'), 'goal')
    goal = (_number(goal_raw, 'x', 'goal', low=-_BIG_M, high=_BIG_M),
            _number(goal_raw, 'y', 'goal', low=-_BIG_M, high=_BIG_M))
    obstacles_raw = raw.get('obstacles', [])
    if obstacles_raw is None:
        obstacles_raw = []
    if not isinstance(obstacles_raw, list):
        raise ScenarioError(f"'obstacles' must be a list, got {type(obstacles_raw).__name__}")
    obstacles = tuple(_obstacle(o, i) for i, o in enumerate(obstacles_raw))
    seen: Dict[int, int] = {}
    for i, o in enumerate(obstacles):
        if o.obstacle_id in seen:
            raise ScenarioError(f'obstacles[{i}].id {o.obstacle_id} duplicates '
                                f'obstacles[{seen[o.obstacle_id]}].id')
        seen[o.obstacle_id] = i
    try:
        faults = parse_faults(raw['faults']) if raw.get('faults') is not None else FaultSpec()
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return Scenario(
        name=name.strip(),
        vehicle=_vehicle(raw['vehicle']),
        goal=goal,
        goal_tolerance=_number(raw, 'goal_tolerance', '', 5.0, low=0.0, low_open=True,
                               high=1.0e4),
        current=_current(raw.get('current')),
        obstacles=obstacles,
        sonar=_sonar(raw.get('sonar')),
        max_time=_number(raw, 'max_time', '', 600.0, low=0.0, low_open=True, high=1.0e6),
        description=description,
        expect=_expect(raw.get('expect')),
        path=path,
        faults=faults,
    )


def load_scenario(path: str) -> Scenario:
    """
    Load and validate a scenario YAML file.

    :raises ScenarioError: the file cannot be read or parsed, or is invalid (names the key).
    """
    try:
        with open(path, 'r', encoding='utf-8') as f:
            raw = yaml.safe_load(f)
    except OSError as e:
        raise ScenarioError(f'cannot read scenario {path}: {e.strerror or e}') from e
    except yaml.YAMLError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else 'syntax error'
        raise ScenarioError(f'scenario {path} is not valid YAML: {first}') from e
    stem = os.path.splitext(os.path.basename(path))[0]
    try:
        return parse_scenario(raw, default_name=stem, path=path)
    except ScenarioError as e:
        raise ScenarioError(f'{path}: {e}') from e

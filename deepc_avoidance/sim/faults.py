"""
Faults on the guidance's inputs as a vehicle's links meet them (pure, seeded, deterministic).

Per input (``odom``: the odometry samples; ``sonar``: the obstacle lists, or the tracker's
updates with raw scans): a drop probability, a fixed delay plus a uniform jitter, duplicates
and reordering (a message held back and delivered just after the next one); and sonar outages
(``start``, ``duration``: every sonar message in that window is lost). A message keeps its stamp
(the time it was measured); it reaches the guidance at its delivery time.

The scenario key (an addition to the contract's scenario format)::

    faults:
      seed: 0                  # optional, added to the run's seed
      odom:  {drop: 0.3, delay: 0.0, jitter: 0.2, duplicate: 0.05, reorder: 0.05}
      sonar: {drop: 0.3, jitter: 0.2}
      sonar_outages: [{start: 40.0, duration: 20.0}]

Probabilities are in 0 .. 1 (drop below 1), times in seconds (>= 0). Unknown keys are an error
naming the key.

On the command line (``benchmark --faults``) the same keys as ``KEY=VALUE`` pairs separated by
commas (``fault_option``): a link key alone sets both links (``drop=0.3``), ``odom.KEY`` or
``sonar.KEY`` one link, ``seed=N`` the seed offset and ``outage=START:DURATION`` a sonar outage
[s]; ``overlay_faults`` puts them over a scenario's own faults.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import heapq
import math
import random
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple


@dataclass(frozen=True)
class LinkFaults:
    """
    Faults of one input link.

    :ivar drop: probability that a message is lost.
    :ivar delay_s: fixed delay [s].
    :ivar jitter_s: extra delay drawn uniformly in 0 .. jitter_s [s].
    :ivar duplicate: probability that a message is delivered twice.
    :ivar reorder: probability that a message is held back and delivered after the next one.
    """

    drop: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0

    @property
    def active(self) -> bool:
        """Tell whether the link changes anything."""
        return any((self.drop, self.delay_s, self.jitter_s, self.duplicate, self.reorder))


@dataclass(frozen=True)
class Outage:
    """A sonar outage: no sonar message from ``start_s`` for ``duration_s`` [s]."""

    start_s: float
    duration_s: float

    def covers(self, t_s: float) -> bool:
        """Tell whether ``t_s`` is inside the outage."""
        return self.start_s <= t_s < self.start_s + self.duration_s


@dataclass(frozen=True)
class FaultSpec:
    """The faults of one run: the two links, the sonar outages, a seed offset."""

    odom: LinkFaults = field(default_factory=LinkFaults)
    sonar: LinkFaults = field(default_factory=LinkFaults)
    sonar_outages: Tuple[Outage, ...] = ()
    seed: int = 0

    @property
    def active(self) -> bool:
        """Tell whether any fault is set."""
        return self.odom.active or self.sonar.active or bool(self.sonar_outages)


_LINK_KEYS = {'drop': 'drop', 'delay': 'delay_s', 'jitter': 'jitter_s',
              'duplicate': 'duplicate', 'reorder': 'reorder'}
_TOP_KEYS = ('seed', 'odom', 'sonar', 'sonar_outages')


def _number(raw: Mapping[str, Any], key: str, where: str, high: float = math.inf,
            below: bool = False) -> float:
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{where}.{key} must be a number, got {value!r}')
    value = float(value)
    within = value < high if below else value <= high
    if not (math.isfinite(value) and value >= 0.0 and within):
        limit = f'below {high:g}' if below else (f'at most {high:g}' if math.isfinite(high)
                                                 else 'finite')
        raise ValueError(f'{where}.{key} must be >= 0 and {limit}, got {raw[key]!r}')
    return value


def _mapping(raw: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(raw, Mapping):
        raise ValueError(f'{where} must be a mapping, got {raw!r}')
    return raw


def _check(raw: Mapping[str, Any], allowed: Tuple[str, ...], where: str) -> None:
    for key in raw:
        if key not in allowed:
            raise ValueError(f'unknown key {where}.{key} (allowed: {", ".join(allowed)})')


def _link(raw: Any, where: str) -> LinkFaults:
    raw = _mapping(raw, where)
    _check(raw, tuple(_LINK_KEYS), where)
    values = {}
    for key, attr in _LINK_KEYS.items():
        if key in raw:
            probability = key in ('drop', 'duplicate', 'reorder')
            values[attr] = _number(raw, key, where, 1.0 if probability else math.inf,
                                   below=key == 'drop')
    return LinkFaults(**values)


def parse_faults(raw: Any) -> FaultSpec:
    """
    Return the ``FaultSpec`` of a scenario's ``faults`` mapping.

    :raises ValueError: unknown keys or bad values (the message names the key).
    """
    raw = _mapping(raw, 'faults')
    _check(raw, _TOP_KEYS, 'faults')
    seed = raw.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f'faults.seed must be an integer >= 0, got {seed!r}')
    outages = []
    items = raw.get('sonar_outages', [])
    if not isinstance(items, list):
        raise ValueError(f'faults.sonar_outages must be a list, got {items!r}')
    for k, item in enumerate(items):
        where = f'faults.sonar_outages[{k}]'
        item = _mapping(item, where)
        _check(item, ('start', 'duration'), where)
        for key in ('start', 'duration'):
            if key not in item:
                raise ValueError(f'{where}.{key} is required')
        outages.append(Outage(_number(item, 'start', where), _number(item, 'duration', where)))
    return FaultSpec(odom=_link(raw.get('odom', {}), 'faults.odom'),
                     sonar=_link(raw.get('sonar', {}), 'faults.sonar'),
                     sonar_outages=tuple(outages), seed=int(seed))


def _option_value(text: str, where: str) -> Any:
    try:
        return int(text) if text.strip().lstrip('+').isdigit() else float(text)
    except ValueError:
        raise ValueError(f'{where} must be a number, got {text!r}') from None


def fault_option(text: str) -> Dict[str, Any]:
    """
    Return the ``faults`` mapping of a command-line spec such as ``drop=0.3,jitter=0.2``.

    ``KEY=VALUE`` pairs separated by commas: a link key (``drop``, ``delay``, ``jitter``,
    ``duplicate``, ``reorder``) sets both links, ``odom.KEY`` / ``sonar.KEY`` one of them,
    ``seed=N`` the seed offset, ``outage=START:DURATION`` [s] adds a sonar outage (repeatable).
    The mapping is checked by ``parse_faults``.

    :raises ValueError: a malformed pair, an unknown key or a bad value (the message names it).
    """
    raw: Dict[str, Any] = {}
    pairs = [item.strip() for item in str(text).split(',') if item.strip()]
    if not pairs:
        raise ValueError('faults: no KEY=VALUE given')
    for item in pairs:
        key, sep, value = item.partition('=')
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise ValueError(f'faults: expected KEY=VALUE, got {item!r}')
        if key == 'seed':
            raw['seed'] = _option_value(value, 'faults.seed')
        elif key == 'outage':
            start, colon, duration = value.partition(':')
            if not colon:
                raise ValueError(f'faults: outage must be START:DURATION [s], got {value!r}')
            raw.setdefault('sonar_outages', []).append(
                {'start': _option_value(start, 'faults.outage start'),
                 'duration': _option_value(duration, 'faults.outage duration')})
        else:
            link, dot, name = key.rpartition('.')
            links = (link,) if dot else ('odom', 'sonar')
            for one in links:
                if one not in ('odom', 'sonar'):
                    raise ValueError(f'unknown key faults.{key} (a link is odom or sonar)')
                raw.setdefault(one, {})[name] = _option_value(value, f'faults.{one}.{name}')
    parse_faults(raw)
    return raw


def overlay_faults(base: FaultSpec, raw: Mapping[str, Any]) -> FaultSpec:
    """
    Return ``base`` with the faults of the mapping ``raw`` put over it.

    The link values ``raw`` sets replace those of ``base`` (the others are kept), its sonar
    outages are added to those of ``base``, its ``seed`` (if set) replaces that of ``base``.

    :raises ValueError: ``raw`` is not a valid ``faults`` mapping (``parse_faults``).
    """
    extra = parse_faults(raw)

    def link(old: LinkFaults, new: LinkFaults, given: Mapping[str, Any]) -> LinkFaults:
        return replace(old, **{_LINK_KEYS[k]: getattr(new, _LINK_KEYS[k]) for k in given})

    return FaultSpec(odom=link(base.odom, extra.odom, raw.get('odom', {})),
                     sonar=link(base.sonar, extra.sonar, raw.get('sonar', {})),
                     sonar_outages=base.sonar_outages + extra.sonar_outages,
                     seed=extra.seed if 'seed' in raw else base.seed)


class FaultyLink:
    """
    One input link: ``send`` messages as they are measured, ``due`` returns what arrives.

    Deterministic for a given ``rng`` and sequence of sends.
    """

    def __init__(self, faults: LinkFaults, rng: random.Random,
                 outages: Tuple[Outage, ...] = ()) -> None:
        """Create the link with its faults and random stream."""
        self.faults = faults
        self.rng = rng
        self.outages = outages
        self._queue: List[Tuple[float, int, Any]] = []  # (delivery time, order, message)
        self._order = 0
        self._held: Optional[Any] = None
        self.sent = self.dropped = self.duplicated = self.reordered = 0

    def _push(self, t_s: float, message: Any) -> None:
        self._order += 1
        heapq.heappush(self._queue, (t_s, self._order, message))

    def send(self, t_s: float, message: Any) -> None:
        """Hand one message measured at ``t_s`` [s] to the link."""
        f, rng = self.faults, self.rng
        self.sent += 1
        if any(o.covers(t_s) for o in self.outages) or (f.drop and rng.random() < f.drop):
            self.dropped += 1
            return
        arrive = t_s + f.delay_s + (rng.uniform(0.0, f.jitter_s) if f.jitter_s else 0.0)
        if self._held is not None:                   # the held one comes right after this one
            held, self._held = self._held, None
            self._push(arrive, message)
            self._push(max(arrive, held[0]), held[1])
        elif f.reorder and rng.random() < f.reorder:
            self._held = (arrive, message)
            self.reordered += 1
        else:
            self._push(arrive, message)
        if f.duplicate and rng.random() < f.duplicate:
            self.duplicated += 1
            self._push(arrive + (rng.uniform(0.0, f.jitter_s) if f.jitter_s else 0.0), message)

    def due(self, t_s: float) -> List[Any]:
        """Return the messages delivered up to ``t_s`` [s], in delivery order."""
        out = []
        while self._queue and self._queue[0][0] <= t_s + 1e-12:
            out.append(heapq.heappop(self._queue)[2])
        return out


class FaultyInputs:
    """The odometry and sonar links of one run, delivering into callbacks."""

    def __init__(self, spec: FaultSpec, seed: int, on_odom: Callable[[Any, float], Any],
                 on_sonar: Callable[[Any, float], Any]) -> None:
        """Create both links (independent seeded streams)."""
        self.spec = spec
        self.odom = FaultyLink(spec.odom, random.Random(f'odom/{seed}/{spec.seed}'))
        self.sonar = FaultyLink(spec.sonar, random.Random(f'sonar/{seed}/{spec.seed}'),
                                spec.sonar_outages)
        self._on_odom = on_odom
        self._on_sonar = on_sonar

    def deliver(self, t_s: float) -> None:
        """Hand every message due by ``t_s`` [s] to its callback with now = ``t_s``."""
        for message in self.odom.due(t_s):
            self._on_odom(message, t_s)
        for message in self.sonar.due(t_s):
            self._on_sonar(message, t_s)

    def counts(self) -> Mapping[str, int]:
        """Return what the links did (sent, dropped, duplicated, reordered per input)."""
        return {f'{name}_{what}': getattr(link, what)
                for name, link in (('odom', self.odom), ('sonar', self.sonar))
                for what in ('sent', 'dropped', 'duplicated', 'reordered')}

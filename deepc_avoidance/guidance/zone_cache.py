"""The safety zones of the current obstacle set, rebuilt only when something changed.

Rebuilt when the obstacles, the current or the parameters change (``geometry.zones``:
enlargement §2.1, deformation §2.3, flyable shaping, merging §2.6); the merged zones and the
single ("leaf") zones of a build are derived once per build.
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

from deepc_avoidance.geometry.zones import ZoneArrays, ZoneBuilder
from deepc_avoidance.types import GuidanceParams, Obstacle, SafetyZone


class ZoneCache:
    """The built safety zones and what is derived from them."""

    def __init__(self, params: GuidanceParams) -> None:
        """Start with no obstacles, no current and ``params``."""
        self.params = params
        self.obstacles: Tuple[Obstacle, ...] = ()
        self.current: Tuple[float, float] = (0.0, 0.0)
        self.built: Tuple[SafetyZone, ...] = ()
        self.built_za = ZoneArrays.of(())
        self.merged: List[Tuple[SafetyZone, Tuple[float, ...]]] = []
        self.merged_keys: frozenset = frozenset()
        self.rebuilds = 0
        """How many times the zones were rebuilt (merging included)."""
        self._builder = ZoneBuilder()
        self._leaves: Optional[Tuple[Tuple[SafetyZone, ...], ZoneArrays]] = None
        self._dirty = True

    def set_params(self, params: GuidanceParams) -> None:
        """Use ``params`` from the next build on."""
        if params != self.params:
            self.params = params
            self._dirty = True

    def set_world(self, obstacles: Tuple[Obstacle, ...], current: Tuple[float, float]) -> None:
        """Set the obstacles and the current [m/s]; the zones are rebuilt if they changed."""
        if obstacles != self.obstacles or current != self.current:
            self.obstacles = obstacles
            self.current = current
            self._dirty = True

    def forget(self) -> None:
        """Forget the merge memory (hysteresis) and rebuild at the next use."""
        self._builder.forget()
        self._dirty = True

    def ensure(self) -> bool:
        """Rebuild the zones if anything changed; return True when they were rebuilt."""
        if not self._dirty:
            return False
        self.built = self._builder.build(self.obstacles, self.current, self.params)
        self.built_za = ZoneArrays.of(self.built)
        self.merged = [(z, row) for z, row in zip(self.built, self.built_za.rows) if z.merged]
        self.merged_keys = frozenset(z.key for z, _ in self.merged)
        self._dirty = False
        self._leaves = None
        self.rebuilds += 1
        return True

    def keys(self) -> Sequence[str]:
        """Return the keys of the built zones and of their members."""
        return [k for z in self.built for k in (z.key,) + z.members]

    def leaves(self) -> Tuple[Tuple[SafetyZone, ...], ZoneArrays]:
        """Return the single (unmerged) safety zones and their arrays, cached per build."""
        if self._leaves is None:
            leaves = tuple(m for z in self.built for m in (z.member_zones if z.merged else (z,)))
            self._leaves = leaves, ZoneArrays.of(leaves)
        return self._leaves

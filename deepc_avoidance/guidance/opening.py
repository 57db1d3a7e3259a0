"""Common zones opened around the vehicle, the way out of them, dead ends and traps.

A merge never swallows the vehicle: a common zone that forms (its member set is new) while the
vehicle is inside it, or that grows over it (the same members, the vehicle outside it at the
previous build and more than ``GROWN_OVER_M`` inside now: a raw sonar's tracks grow as more of a
body is seen, scan Monte Carlo seeds 53 and 189), is *opened* — its members are used as separate
zones (§2.5) — until the vehicle is outside its ellipse; then it closes and is passed as one
zone. One the vehicle drives into is not opened: its escape leads out. While it is open the
vehicle follows the way out through free water (``geometry.free_space``): a grid outside every
single zone, the cost-to-go to the exits outside the common zone, the farthest cell of the way
seen in a straight line as the target. A seam between overlapping zones is never a passage.

Dead ends are remembered: the static walls of an opened zone are kept while the vehicle is in
it (the sonar sees a sector ahead and forgets what it no longer sees), and after the vehicle
left it farther from the goal than it was when it opened (it had to turn back) they are kept as
a dead end until the zone no longer stands between the vehicle and the goal. When no exit can
be reached the vehicle is trapped: it loiters around the reachable free cell farthest from
every zone, and ``trapped`` says why (docs/METHOD.md, "Seams, dead ends and traps").
"""

from __future__ import annotations

import math
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

from deepc_avoidance.geometry.free_space import escape_map, EscapeMap
from deepc_avoidance.geometry.zones import (boundary_point, radial_distance,
                                            radial_distance_point, segment_meets_zone,
                                            ZoneArrays)
from deepc_avoidance.types import GuidanceParams, Obstacle, SafetyZone, wrap_angle
import numpy as np

from .evaluator import FieldEvaluator
from .latch import REVERSAL_RAD

ESCAPE_CELL_M = 4.0
"""Cell [m] of the free-water grid of an opened common zone (``geometry.free_space``)."""

FINE_ESCAPE_CELL_M = 2.0
"""Cell [m] of the grid tried before the vehicle is called trapped: free water narrower than
the coarse grid resolves (a channel between two walls' zones, trap Monte Carlo seed 477: 10 m
between the zones of two 107 m walls) is still a way out."""

PREDICTION_S = 40.0
"""Horizon [s] of the prediction that chooses between leaving a moving group and going on."""

PREDICTION_DT_S = 0.5
"""Step [s] of that prediction."""

ESCAPE_LOOKAHEAD_M = 60.0
"""The way out of an opened common zone is steered for this far ahead along it [m]."""

STATIC_MPS = 0.05
"""Obstacles slower than this [m/s] are static: walls of a group that may be a dead end."""

ROUTE_CALM_M = 50.0
"""The free-water route is used only when no moving zone comes this close to the group [m]."""

ROUTE_CHECK_S = 300.0
"""A static group's chosen way is followed this long [s] to see whether it leads into a seam."""

ROUTE_DEPTH_FACTOR = 0.5
"""The free-water route is taken when the way chosen goes deeper into a member zone than this
many vehicle lengths in prediction. The prediction's vehicle turns at the full rate at once; the
flown one went much deeper (trap Monte Carlo seed 789: predicted 3.4 m into a member zone, flown
through the zone to 4.6 m inside the rock itself)."""

GROWN_OVER_M = 0.5
"""A common zone opens when a rebuild moves its boundary deeper than this [m] over the vehicle
(outside it as built before). Less is jitter of the tracks' fits, and the closed zone's inner
ring carries a vehicle that rides its tangent on round it: at 0 m a rebuild 0.11 m over the
vehicle opened a group in a current, which then led it into a seam (currents Monte Carlo seed
137, clearance 1.1 m; 13.5 m with this). Raw-scan seeds 53 and 189 (grown 2.8-53 m and
0.14-1.55 m over the vehicle) are still opened and flown clear; at 2.9 m they collided again."""

ROUTE_RECHECK_M = 10.0
"""A static group left as predicted is checked again, from where the vehicle is, this often [m]."""

Row = Tuple[float, ...]
"""A ``ZoneArrays`` row (cx, cy, a, b, cos, sin)."""

Merged = Sequence[Tuple[SafetyZone, Row]]
"""The merged zones of a build with their rows."""


class OpenedZones:
    """Which common zones are open, and the state of the way out of them."""

    def __init__(self) -> None:
        """Start with nothing open and nothing remembered."""
        self.open: frozenset = frozenset()
        self._known: frozenset = frozenset()        # merged keys of the previous update
        self._build: Merged = []                    # merged list of the last build seen
        self._opened_at: Dict[str, float] = {}      # open zone -> distance to goal then [m]
        # common zone -> (its static walls, its row, dead end)
        self._kept: Dict[str, Tuple[Tuple[Obstacle, ...], Row, bool]] = {}
        self._maps: Dict[str, EscapeMap] = {}       # open zone -> escape map (per build)
        self._go_on: Dict[str, bool] = {}           # open group -> on toward the goal
        self._route: set = set()                    # open groups left through free water
        self._routed: List[frozenset] = []          # their member sets (growth keeps the route)
        self._checked_at: Dict[str, Tuple[float, float]] = {}   # group -> position of its check
        self._target: Optional[Tuple[float, float]] = None
        self._refuge: Optional[Tuple[float, float, float]] = None
        self.trapped: Optional[str] = None
        """Why the vehicle cannot leave the opened common zone it is in, or None."""

    @property
    def dead_ends(self) -> Tuple[str, ...]:
        """Keys of the common zones remembered as dead ends (their walls are kept)."""
        return tuple(sorted(k for k, (_, _, dead) in self._kept.items() if dead))

    def reset(self) -> None:
        """Forget what is open and the way out (kept walls: ``forget_kept``)."""
        self.open = self._known = frozenset()
        self._build = []
        self._maps = {}
        self._go_on = {}
        self._route = set()
        self._routed = []
        self._checked_at = {}
        self._opened_at = {}
        self.trapped = None

    def on_rebuild(self, merged_keys: frozenset) -> frozenset:
        """Zones were rebuilt: escape maps are stale; return the open zones still there."""
        self._maps = {}
        return self.open & merged_keys

    def set_open(self, keys: frozenset) -> None:
        """Set the open zones (decisions of zones no longer open are forgotten)."""
        self.open = frozenset(keys)
        self._go_on = {k: v for k, v in self._go_on.items() if k in self.open}
        self._checked_at = {k: v for k, v in self._checked_at.items() if k in self.open}
        self._route &= self.open

    # --- kept walls ------------------------------------------------------------------------
    def with_kept(self, seen: Tuple[Obstacle, ...]) -> Tuple[Obstacle, ...]:
        """Return the obstacles seen plus the kept walls that are not among them."""
        if not self._kept:
            return seen
        keys = {o.key for o in seen}
        extra = {o.key: o for walls, _, _ in self._kept.values() for o in walls
                 if o.key not in keys}
        return seen + tuple(extra[k] for k in sorted(extra)) if extra else seen

    def forget_kept(self) -> bool:
        """Drop every kept wall (new goal, reset); return whether there were any."""
        had = bool(self._kept)
        self._kept = {}
        return had

    def release(self, px: float, py: float, goal: Tuple[float, float]) -> bool:
        """Forget dead ends that no longer stand between vehicle and goal; True if any."""
        done = [k for k, (_, row, dead) in self._kept.items()
                if dead and radial_distance_point(px, py, row) > 0.0
                and not segment_meets_zone(row, px, py, goal)]
        for key in done:
            del self._kept[key]
        return bool(done)

    @property
    def keeps_walls(self) -> bool:
        """Tell whether any walls are kept."""
        return bool(self._kept)

    def _keep_walls(self, zone: SafetyZone, row: Row, obstacles: Iterable[Obstacle]) -> None:
        """Keep the static walls of an opened common zone while the vehicle is inside it.

        Every opened group, however it is left (trap seed 31: a cup left by its exit point lost
        its rocks out of the sonar's view while the vehicle went round it).
        """
        members = set(zone.members)
        walls = tuple(o for o in obstacles if o.key in members
                      and math.hypot(o.vx_mps, o.vy_mps) <= STATIC_MPS)
        if walls:
            self._kept[zone.key] = (walls, row, False)

    # --- opening and closing ---------------------------------------------------------------
    def update(self, px: float, py: float, goal: Tuple[float, float], merged: Merged,
               merged_keys: frozenset, obstacles: Sequence[Obstacle]) -> Optional[frozenset]:
        """Open common zones that formed around or grew over the vehicle; close those it left.

        Returns the new set of open zones when it changed, else None. A zone left farther
        from the goal than the vehicle was when it opened becomes a dead end.
        """
        grew = self._grown_over(px, py, merged)
        if not self.open and merged_keys <= self._known and not grew:
            self._known = merged_keys
            return None
        opened = set()
        dist_goal = math.hypot(goal[0] - px, goal[1] - py)
        for z, row in merged:
            inside = radial_distance_point(px, py, row) < 0.0
            if inside and (z.key in self.open or z.key not in self._known or z.key in grew):
                opened.add(z.key)
                self._opened_at.setdefault(z.key, dist_goal)
                self._keep_walls(z, row, obstacles)
        for key, (walls, row, dead) in list(self._kept.items()):
            if dead or key in opened:
                continue
            if (radial_distance_point(px, py, row) > 0.0
                    and dist_goal > self._opened_at.get(key, math.inf)):
                self._kept[key] = (walls, row, True)      # left away from the goal: dead end
            else:
                del self._kept[key]
        self._opened_at = {k: v for k, v in self._opened_at.items() if k in opened}
        if not opened:
            self._routed = []             # out of every group: nothing left to grow
        self._known = merged_keys
        return frozenset(opened) if opened != self.open else None

    def _grown_over(self, px: float, py: float, merged: Merged) -> set:
        """Return the common zones that grew over the vehicle at this build (same members).

        Only a new build (a new ``merged`` list of the zone cache) can grow a zone, so between
        builds this is one identity check per step.
        """
        if merged is self._build:
            return set()
        before = {z.key: row for z, row in self._build}
        self._build = merged
        return {z.key for z, row in merged
                if z.key in before and before[z.key] is not row
                and radial_distance_point(px, py, row) < -GROWN_OVER_M
                and radial_distance_point(px, py, before[z.key]) >= 0.0}

    # --- exit or go on, predicted; the free-water route when that leads into a seam --------
    def decide(self, px: float, py: float, yaw: float, goal: Tuple[float, float],
               merged: Merged, obstacles: Sequence[Obstacle], leaves: Tuple[SafetyZone, ...],
               leaf_za: ZoneArrays, ev: FieldEvaluator, params: GuidanceParams,
               latch_side: Optional[float] = None) -> None:
        """For opened groups: leave by the exit point, go on, or take the free-water route.

        Both the exit point and going on toward the goal through the group are predicted when
        a group opens (``predict_clearance``, ``PREDICTION_S``); the goal is kept when its
        predicted path stays out of every member zone or further from them than the exit's.
        For a group of static obstacles the way chosen is then followed further
        (``ROUTE_CHECK_S``): if it would go deeper than half a vehicle length into a member zone
        (``ROUTE_DEPTH_FACTOR``) — a seam between two overlapping members, the far end of a dead
        end (measured 19-30 m deep on the trap library) — the group is left by the way out through
        free water instead (``escape``). A graze (0.5 m on Monte Carlo seed 855) is left to the
        members' own fields, which the free-water route's sharper turns would not improve. That
        check is made again every ``ROUTE_RECHECK_M`` the vehicle flies while the group is open,
        from where it is and with the turn it has latched (``latch_side``): the way flown is not
        the way predicted when a latched turn was reversed (trap Monte Carlo seed 789: a cup of
        rocks entered deeper on the turn to the other side, whose exit point then led along the
        inner seams of the cup). The route is kept when the group grows (a new wall comes into
        view); while the vehicle is inside or next to a member, that member's radial escape leads
        and the last waypoint is kept. A group with a mover in it or near it (``ROUTE_CALM_M``)
        has no free-water route: the free water is planned on a snapshot of the zones, and where
        they move it led vehicles back across gaps that movers were closing (Monte Carlo seeds
        38, 46, 612). Going on through such a group is predicted again at each check, from where
        the vehicle is, and given up for the exit point when it now leads into a member zone and
        the exit does not (``_exit_now_better``): decided once, a way chosen on the zones seen
        when the group opened was followed into the seam of two member zones that grew and
        closed in later (scan Monte Carlo seed 663, -6.2 m).
        """
        new = [z for z, _ in merged if z.key in self.open and z.key not in self._go_on]
        args = (px, py, yaw, goal, self.open, merged, obstacles, leaves, leaf_za, ev, params)
        if new:
            via_goal = predict_clearance(*args, use_exit=False, latch_side=latch_side)
            via_exit = predict_clearance(*args, use_exit=True, latch_side=latch_side)
            go_on = via_goal >= 0.0 or via_goal > via_exit
            for z in new:
                self._go_on[z.key] = go_on
        due = [z for z, _ in merged if z.key in self.open and z.key not in self._route
               and (z in new or math.hypot(px - self._checked_at[z.key][0],
                                           py - self._checked_at[z.key][1]) >= ROUTE_RECHECK_M)]
        if not due:
            return
        moving = {o.key for o in obstacles if math.hypot(o.vx_mps, o.vy_mps) > STATIC_MPS}
        movers = [m for m in leaves if m.key in moving]
        checks: Dict[bool, float] = {}
        exit_better: Optional[bool] = None
        for z in due:
            self._checked_at[z.key] = (px, py)
            members = frozenset(z.members)
            if any(old <= members for old in self._routed):
                self._route.add(z.key)    # a route group that grew (a wall came into view)
                self._routed.append(members)
                continue
            if any(math.hypot(m.cx_m - z.cx_m, m.cy_m - z.cy_m) < z.a_m + m.a_m + ROUTE_CALM_M
                   for m in movers):
                # not a static neighbourhood: no free-water route, but going on is predicted
                # again from here, with the zones as they are now (scan Monte Carlo seed 663)
                if self._go_on[z.key] and z not in new:
                    if exit_better is None:   # the same prediction for every group due
                        exit_better = _exit_now_better(args, params, latch_side)
                    self._go_on[z.key] = not exit_better
                continue
            go_on = self._go_on[z.key]
            if go_on not in checks:
                checks[go_on] = predict_clearance(*args, use_exit=not go_on,
                                                  horizon_s=ROUTE_CHECK_S,
                                                  latch_side=latch_side)
            if checks[go_on] < -ROUTE_DEPTH_FACTOR * params.vehicle_length_m:
                self._route.add(z.key)
                self._routed.append(members)

    # --- the way out -----------------------------------------------------------------------
    def escape(self, px: float, py: float, goal: Tuple[float, float], merged: Merged,
               leaves: ZoneArrays, params: GuidanceParams
               ) -> Tuple[Optional[Tuple[float, float]], Optional[Tuple[float, float, float]]]:
        """Way out of the opened common zone the vehicle is in: (target, trapped loiter).

        The target is the waypoint of the zone's escape map. On no free cell (inside a member
        zone, whose own radial escape leads) the last target is kept. When no exit can be
        reached the loiter circle around the refuge is returned (kept while off the free
        water). (None, None) outside every opened zone.
        """
        self.trapped = None
        for z, row in merged:
            if z.key not in self.open or radial_distance_point(px, py, row) >= 0.0:
                continue
            if z.key not in self._route:             # as predicted: exit point or go on
                if self._go_on.get(z.key, True):
                    continue
                self._target = self._refuge = None
                return exit_point(row, px, py, params.inner_ring_m), None
            emap = self._maps.get(z.key)
            if emap is None:
                emap = self._maps[z.key] = escape_map(
                    row, leaves, goal, cell_m=ESCAPE_CELL_M, clearance_m=ESCAPE_CELL_M,
                    exit_margin_m=max(params.inner_ring_m, 1.0))
            start = emap.start_cell(px, py)
            if (start is not None and math.isinf(emap.cost_m[start])
                    and emap.cell_m > FINE_ESCAPE_CELL_M):
                # no way out at this resolution: look again on the fine grid (once per build)
                emap = self._maps[z.key] = escape_map(
                    row, leaves, goal, cell_m=FINE_ESCAPE_CELL_M, clearance_m=FINE_ESCAPE_CELL_M,
                    exit_margin_m=max(params.inner_ring_m, 1.0))
                start = emap.start_cell(px, py)
            if start is not None and math.isinf(emap.cost_m[start]):
                refuge = emap.refuge(px, py)
                self._refuge = (refuge[0], refuge[1], params.min_curvature_radius_m)
                self._target = None
            elif start is not None:
                self._refuge = None
                self._target = emap.waypoint(px, py, ESCAPE_LOOKAHEAD_M)
            if self._refuge is not None:
                self.trapped = (f'no way out of {z.key} in what the sonar has seen: '
                                'loitering in free water')
                return None, self._refuge
            return self._target or exit_point(row, px, py, params.inner_ring_m), None
        self._target = self._refuge = None
        return None, None


def _exit_now_better(args: tuple, params: GuidanceParams,
                     latch_side: Optional[float]) -> bool:
    """Tell whether a group being gone through is now better left by its exit point.

    True when going on toward the goal is predicted (``PREDICTION_S``, from where the vehicle
    is now) to go deeper than ``ROUTE_DEPTH_FACTOR`` vehicle lengths into a member zone and the
    exit is predicted to stay at least a vehicle length out of every member zone. Only a clear
    exit replaces the way chosen, and the prediction flies an ideal vehicle: with both
    predicted into a member zone it is no guide (obstacle-list Monte Carlo seed 38: going on
    -10.2 m, the exit -6.5 m predicted; taken, the exit collided, 0.6 m clearance, where going
    on flies clear by 10.9 m), and an exit predicted to pass 3.5 m from a member zone was
    taken while the group was still growing around the vehicle, which then went 50 s inside it
    and hit a rock (scan Monte Carlo seed 590, -5.3 m; going on flies clear by 13.8 m).
    """
    via_goal = predict_clearance(*args, use_exit=False, latch_side=latch_side)
    if via_goal >= -ROUTE_DEPTH_FACTOR * params.vehicle_length_m:
        return False
    return (predict_clearance(*args, use_exit=True, latch_side=latch_side)
            >= params.vehicle_length_m)


def predict_clearance(px: float, py: float, yaw: float, goal: Tuple[float, float],
                      open_keys: frozenset, merged: Merged, obstacles: Sequence[Obstacle],
                      leaves: Tuple[SafetyZone, ...], leaf_za: ZoneArrays, ev: FieldEvaluator,
                      params: GuidanceParams, *, use_exit: bool,
                      horizon_s: float = None, latch_side: Optional[float] = None) -> float:
    """Return the smallest distance [m] to a member zone along a predicted path (< 0: inside).

    The vehicle flies at cruise speed, turning at most at max_turn_rate toward the field of
    ``ev`` (toward the exit point when ``use_exit``, else the goal), for ``horizon_s``
    (default ``PREDICTION_S``) or until it is outside every opened zone; the single zones
    move with their obstacles. A turn through a reversal (the field more than 90 deg from
    the heading) goes the way ``latch.TurnLatch`` would: on ``latch_side`` (+1 left, -1 right)
    while that is latched, else the shorter way, held until the field is within 90 deg.
    """
    if not leaves:
        return math.inf
    velocity = {o.key: (o.vx_mps, o.vy_mps) for o in obstacles}
    vel = np.array([velocity.get(z.key, (0.0, 0.0)) for z in leaves], float).reshape(-1, 2)
    idx = np.arange(len(leaves))
    opened = [row for z, row in merged if z.key in open_keys]
    exits = [(z, row) for z, row in merged if z.key in open_keys] if use_exit else []
    turn_step = params.max_turn_rate_radps * PREDICTION_DT_S
    x, y, psi = px, py, yaw
    g = goal
    turn = latch_side

    def side(i: int) -> float:              # per-point side toward the current target g
        row = ev.za.rows[i]
        ax, ay = g[0] - row[0], g[1] - row[1]
        return 1.0 if ax * (y - row[1]) - ay * (x - row[0]) >= 0.0 else -1.0

    best = math.inf
    for k in range(int((horizon_s or PREDICTION_S) / PREDICTION_DT_S)):
        pts = np.array([[x, y]]) - vel * (k * PREDICTION_DT_S)
        best = min(best, float(np.min(radial_distance(pts, leaf_za, idx))))
        if not any(radial_distance_point(x, y, row) < 0.0 for row in opened):
            break
        inside = [row for _, row in exits if radial_distance_point(x, y, row) < 0.0]
        g = exit_point(inside[0], x, y, params.inner_ring_m) if inside else goal
        gx, gy, _, _, _ = ev.field_point(x, y, g, side)
        delta = wrap_angle(math.atan2(gy, gx) - psi)
        if turn is None and abs(delta) > REVERSAL_RAD:
            turn = 1.0 if delta >= 0.0 else -1.0
        if turn is not None:
            to_go = math.fmod(turn * delta + 2.0 * math.pi, 2.0 * math.pi)
            if to_go <= REVERSAL_RAD or to_go >= 2.0 * math.pi - REVERSAL_RAD:
                turn = None
            else:
                delta = turn * to_go
        psi += min(max(delta, -turn_step), turn_step)
        x += params.cruise_speed_mps * PREDICTION_DT_S * math.cos(psi)
        y += params.cruise_speed_mps * PREDICTION_DT_S * math.sin(psi)
    return best


def exit_point(row: Row, px: float, py: float, inner_ring_m: float) -> Tuple[float, float]:
    """Return the point [m] ``inner_ring_m`` beyond a zone on the ray from its centre."""
    wx, wy, _, _, _ = boundary_point(row, px, py)
    cx, cy = row[0], row[1]
    out = max(inner_ring_m, 1.0) / max(math.hypot(wx - cx, wy - cy), 1e-9)
    return wx + (wx - cx) * out, wy + (wy - cy) * out


def split_open(built: Tuple[SafetyZone, ...], open_keys: frozenset) -> List[SafetyZone]:
    """Return the built zones with the common zones ``open_keys`` split into their members."""
    zones: List[SafetyZone] = []
    for z in built:
        zones.extend(z.member_zones if z.key in open_keys else (z,))
    return zones

"""Free water inside a common safety zone, and the way out of it (our measure, not the paper's).

A common zone (§2.6) that forms around the vehicle is opened: its members are flown as single
zones (§2.5) until the vehicle is outside the common ellipse. Where members overlap, the union
of their zones is closed: a seam between two overlapping zones is not a passage, however the
members' single fields point there. So the way out is searched in free water: a grid over the
common zone, a cell free when it is at least ``clearance_m`` outside EVERY safety zone (so the
straight segment between two neighbouring free cells is outside every zone as well), and the
cost-to-go of every free cell to the outside, computed once per zone build by Dijkstra
(``scipy.sparse.csgraph``) from the exit cells:

    cost(cell) = min over exit cells e of [ path length(cell -> e) + |e - goal| ]   [m]

Exit cells are free cells at least ``exit_margin_m`` outside the common ellipse. The vehicle
follows the cost downhill, aiming at the farthest cell of that path it sees in straight line
(``EscapeMap.waypoint``): through a gap toward the goal when the group leaves one, back out of
the mouth of a dead end when it does not. When no exit is reachable from the vehicle's cell
(``cost == inf``) the vehicle is trapped in what the sonar has seen: ``EscapeMap.refuge`` gives
the reachable free cell farthest from every zone, where it can loiter safely.

The distance used is a lower bound of the Euclidean distance to an ellipse: with
u = (R^T (x - c)) / (a, b) (eqs. 10-12) and rho = |u|, the gauge rho is convex, so
rho(x) - 1 <= |grad rho(x)| |x - y| for every y in the zone, i.e.
d(x) >= (rho - 1) rho / |(u_x / a, u_y / b)| (exact for circles). A cell called free is free.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Tuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .zones import radial_distance, ZoneArrays
from ..types import SafetyZone

MAX_CELLS = 40000
"""Most grid cells of one escape map; a larger common zone gets coarser cells."""

_NEIGHBOURS = ((1, 0), (0, 1), (1, 1), (1, -1))
"""Half of the 8-neighbourhood (each edge is added once, the graph is undirected)."""


def clearance_lower_bound(points: np.ndarray, za: ZoneArrays) -> np.ndarray:
    """Lower bound [m] of the Euclidean distance from points (N, 2) to every zone: (N, Z).

    Negative inside a zone. See the module docstring for the bound.
    """
    p = points[:, None, :] - za.centre[None]
    c, s = np.cos(za.theta)[None], np.sin(za.theta)[None]
    ux = (c * p[..., 0] + s * p[..., 1]) / za.a[None]
    uy = (-s * p[..., 0] + c * p[..., 1]) / za.b[None]
    rho = np.hypot(ux, uy)
    grad = np.hypot(ux / za.a[None], uy / za.b[None])
    with np.errstate(divide='ignore', invalid='ignore'):
        d = (rho - 1.0) * rho / grad
    return np.where(grad > 1e-12, d, -za.b[None])


@dataclass(frozen=True)
class EscapeMap:
    """Cost-to-go of the free water in and around one common zone.

    Attributes:
        x0_m, y0_m: centre of cell (0, 0) [m].
        cell_m: cell size [m].
        free: (ny, nx) free cells (``clearance_m`` outside every zone).
        exits: (ny, nx) exit cells (free, ``exit_margin_m`` outside the common zone).
        cost_m: (ny, nx) cost-to-go [m]; inf where no exit can be reached.
        clearance_m: (ny, nx) lower bound of the distance to the nearest zone [m].
    """

    x0_m: float
    y0_m: float
    cell_m: float
    free: np.ndarray
    exits: np.ndarray
    cost_m: np.ndarray
    clearance_m: np.ndarray

    def centre(self, i: int, j: int) -> Tuple[float, float]:
        """Return the centre [m] of cell (row i, column j)."""
        return self.x0_m + j * self.cell_m, self.y0_m + i * self.cell_m

    def cell(self, x_m: float, y_m: float) -> Optional[Tuple[int, int]]:
        """Return the grid indices (row, column) of a point, or None outside the grid."""
        j = int(round((x_m - self.x0_m) / self.cell_m))
        i = int(round((y_m - self.y0_m) / self.cell_m))
        ny, nx = self.free.shape
        return (i, j) if 0 <= i < ny and 0 <= j < nx else None

    def start_cell(self, x_m: float, y_m: float, search: int = 2) -> Optional[Tuple[int, int]]:
        """Return the free cell nearest the point within ``search`` cells, or None."""
        here = self.cell(x_m, y_m)
        if here is None:
            return None
        i0, j0 = here
        ny, nx = self.free.shape
        best, best_d = None, math.inf
        for i in range(max(0, i0 - search), min(ny, i0 + search + 1)):
            for j in range(max(0, j0 - search), min(nx, j0 + search + 1)):
                if self.free[i, j]:
                    cx, cy = self.centre(i, j)
                    d = math.hypot(cx - x_m, cy - y_m)
                    if d < best_d:
                        best, best_d = (i, j), d
        return best

    def cost_at(self, x_m: float, y_m: float) -> float:
        """Return the cost-to-go [m] at a point (inf: no way out from there, or not free)."""
        start = self.start_cell(x_m, y_m)
        return math.inf if start is None else float(self.cost_m[start])

    def path(self, start: Tuple[int, int], max_cells: int) -> list:
        """Cells from ``start`` downhill along the cost to an exit (at most ``max_cells``)."""
        ny, nx = self.free.shape
        out = [start]
        i, j = start
        while len(out) < max_cells and not self.exits[i, j]:
            best, best_cost = None, self.cost_m[i, j]
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di or dj) and 0 <= a < ny and 0 <= b < nx and \
                            self.cost_m[a, b] < best_cost:
                        best, best_cost = (a, b), self.cost_m[a, b]
            if best is None:
                break
            i, j = best
            out.append(best)
        return out

    def visible(self, x_m: float, y_m: float, tx_m: float, ty_m: float) -> bool:
        """Tell whether the segment from (x, y) to (tx, ty) runs through free cells only."""
        n = max(1, int(math.ceil(math.hypot(tx_m - x_m, ty_m - y_m) / (0.5 * self.cell_m))))
        for k in range(1, n + 1):
            c = self.cell(x_m + (tx_m - x_m) * k / n, y_m + (ty_m - y_m) * k / n)
            if c is None or not self.free[c]:
                return False
        return True

    def waypoint(self, x_m: float, y_m: float, lookahead_m: float
                 ) -> Optional[Tuple[float, float]]:
        """Point [m] to steer for: the farthest cell of the way out seen in straight line.

        None when the vehicle is not on free water of the map or no exit can be reached.
        """
        start = self.start_cell(x_m, y_m)
        if start is None or not math.isfinite(self.cost_m[start]):
            return None
        cells = self.path(start, max(2, int(lookahead_m / self.cell_m) + 1))
        sx, sy = self.centre(*start)
        target = (sx, sy)
        for c in cells[1:]:
            point = self.centre(*c)
            if not self.visible(sx, sy, point[0], point[1]):
                break
            target = point
        return target

    def refuge(self, x_m: float, y_m: float) -> Optional[Tuple[float, float, float]]:
        """(x, y, clearance) [m] of the reachable free cell farthest from every zone, or None."""
        start = self.start_cell(x_m, y_m)
        if start is None:
            return None
        reach = _reachable(self.free, start)
        clearance = np.where(reach, self.clearance_m, -np.inf)
        i, j = np.unravel_index(int(np.argmax(clearance)), clearance.shape)
        cx, cy = self.centre(int(i), int(j))
        return cx, cy, float(clearance[i, j])


def _reachable(free: np.ndarray, start: Tuple[int, int]) -> np.ndarray:
    """Free cells 8-connected to ``start`` (breadth-first flood fill)."""
    ny, nx = free.shape
    seen = np.zeros_like(free)
    seen[start] = True
    frontier = [start]
    while frontier:
        nxt = []
        for i, j in frontier:
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if 0 <= a < ny and 0 <= b < nx and free[a, b] and not seen[a, b]:
                        seen[a, b] = True
                        nxt.append((a, b))
        frontier = nxt
    return seen


def _zone(row: Tuple[float, ...]) -> SafetyZone:
    """Return the zone of a ``ZoneArrays`` row."""
    cx, cy, a, b, c, s = row
    return SafetyZone('common', cx, cy, a, b, math.atan2(s, c))


def escape_map(common: Tuple[float, ...], zones: ZoneArrays, goal_xy: Tuple[float, float], *,
               cell_m: float, clearance_m: float, exit_margin_m: float) -> EscapeMap:
    """Build the escape map of one common zone.

    Args:
        common: the common zone as a ``ZoneArrays`` row (cx, cy, a, b, cos, sin).
        zones: every single safety zone that can bound the free water (members and others).
        goal_xy: the goal [m]; an exit costs its straight distance to it.
        cell_m: grid cell [m] (coarsened so that the grid has at most ``MAX_CELLS`` cells).
        clearance_m: a free cell is at least this far outside every zone [m]; at least
            cell_m / sqrt(2) so that neighbouring free cells see each other.
        exit_margin_m: an exit cell is at least this far outside the common zone [m].

    Returns:
        The ``EscapeMap``.
    """
    cx, cy, a, b, c, s = common
    hx = math.sqrt((a * c) ** 2 + (b * s) ** 2) + exit_margin_m + 2.0 * cell_m
    hy = math.sqrt((a * s) ** 2 + (b * c) ** 2) + exit_margin_m + 2.0 * cell_m
    cell_m = max(cell_m, math.sqrt(4.0 * hx * hy / MAX_CELLS))
    clearance_m = max(clearance_m, cell_m / math.sqrt(2.0))
    nx, ny = int(math.ceil(2.0 * hx / cell_m)) + 1, int(math.ceil(2.0 * hy / cell_m)) + 1
    x0, y0 = cx - hx, cy - hy
    xs = x0 + cell_m * np.arange(nx)
    ys = y0 + cell_m * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    if len(zones):
        clearance = clearance_lower_bound(pts, zones).min(axis=1)
    else:
        clearance = np.full(len(pts), np.inf)
    free = clearance >= clearance_m
    outside = radial_distance(pts, ZoneArrays.of((_zone(common),)))[:, 0] >= exit_margin_m
    exits = free & outside
    cost = _cost_to_go(free.reshape(ny, nx), exits.reshape(ny, nx), pts, goal_xy, cell_m)
    return EscapeMap(float(x0), float(y0), float(cell_m), free.reshape(ny, nx),
                     exits.reshape(ny, nx), cost, clearance.reshape(ny, nx))


def _cost_to_go(free: np.ndarray, exits: np.ndarray, pts: np.ndarray,
                goal_xy: Tuple[float, float], cell_m: float) -> np.ndarray:
    """Return the Dijkstra cost over the free cells from a source joined to every exit."""
    ny, nx = free.shape
    n = ny * nx
    index = np.arange(n).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for di, dj in _NEIGHBOURS:
        i0, i1, j0, j1 = max(0, -di), ny - max(0, di), max(0, -dj), nx - max(0, dj)
        both = free[i0:i1, j0:j1] & free[i0 + di:i1 + di, j0 + dj:j1 + dj]
        rows.append(index[i0:i1, j0:j1][both])
        cols.append(index[i0 + di:i1 + di, j0 + dj:j1 + dj][both])
        weights.append(np.full(len(rows[-1]), cell_m * math.hypot(di, dj)))
    exit_idx = index[exits]
    rows.append(np.full(len(exit_idx), n))
    cols.append(exit_idx)
    weights.append(np.hypot(pts[exit_idx, 0] - goal_xy[0], pts[exit_idx, 1] - goal_xy[1]) + 1e-6)
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n + 1, n + 1)).tocsr()
    dist = dijkstra(graph, directed=False, indices=n)
    return dist[:n].reshape(ny, nx)

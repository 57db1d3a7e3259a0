"""
Clustering of world-frame returns (pure numpy/scipy).

Two returns are linked when their distance is at most

    link = cluster_distance + LINK_BEAM_FACTOR * beam_width * range * beam_gap

(``GRAZING_BEAM_FACTOR`` instead of ``LINK_BEAM_FACTOR`` for returns at most
``GRAZING_MAX_GAP`` beams apart: a surface seen near grazing)

``beam_width`` is the scan's angle increment [rad], ``range`` the larger of the two ranges [m]
and ``beam_gap`` the number of beams between them: neighbouring beams on a surface are
``range * beam_width`` apart (more on an oblique surface), so a fixed distance would split a
far obstacle into single points and merge near ones. Returns of a fan are linked to the next
``LINK_LOOKAHEAD`` returns in beam order that are at most ``MAX_BEAM_GAP`` beams away
(bridging dropped beams and isolated clutter between them); point clouds (no beam order)
are linked by a k-d tree with ``beam_width`` 0 unless
given. Clusters are the connected components; those with fewer than ``min_points`` returns are
dropped (isolated clutter, speckle).
"""

from __future__ import annotations

from typing import List

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

LINK_BEAM_FACTOR = 2.0
"""Allowed gap in units of the beam spacing at that range (surfaces up to 60 deg oblique)."""

GRAZING_BEAM_FACTOR = 6.0
"""... and, for a smooth surface, about 1 / sin(lambda) for surfaces seen down to lambda = 10
deg from grazing (the adaptive breakpoint of Borges and Aldon, 2004). A long rock seen nearly
end-on returns one beam every ~15 m along its side: with the factor 2 alone it fell apart
into pieces whose centres slid along it as the vehicle passed."""

GRAZING_MAX_GAP = 2
"""... for returns at most this many beams apart (one lost beam bridged): the wider gaps of
``MAX_BEAM_GAP`` at the grazing factor would merge neighbouring obstacles far away."""

JUMP_STEP_RATIO = 0.4
"""A grazing link (one that only ``GRAZING_BEAM_FACTOR`` allows) is an occlusion jump, and is
not made, when the steps into its near return and out of its far return (from the return before
it and to the one after it in beam order) are both shorter than this fraction of it: one large
step between two smooth runs is the edge of a rock and the face of another behind it, where a
surface seen near grazing recedes in steps of similar length (Monte Carlo ``--sensor scan``
seed 691: a rock's edge at 118 m joined, every other scan, the rock 25 m behind it; the track
took the pair's 60-160 m ellipse in turns with its own 18 m one, and its zone swept over the
vehicle). Where either neighbour is missing the link is made, as before."""

LINK_LOOKAHEAD = 3
"""A return of a fan is linked to at most this many following returns in beam order."""

MAX_BEAM_GAP = 3
"""... and only when at most this many beams apart (two lost beams bridged): the gap between
two obstacles on either side of an empty sector must not be bridged by its width."""


def link_distance(cluster_distance_m: float, beam_width_rad: float, range_m: np.ndarray,
                  beam_gap: np.ndarray, factor: float = LINK_BEAM_FACTOR) -> np.ndarray:
    """Return the largest linking distance [m] for returns at ``range_m``, ``beam_gap`` apart."""
    return cluster_distance_m + factor * abs(beam_width_rad) * range_m * beam_gap


def _fan_labels(xy: np.ndarray, ranges: np.ndarray, beam: np.ndarray, beam_width_rad: float,
                cluster_distance_m: float) -> np.ndarray:
    """
    Label the returns of a fan (beam order): the connected components of the links.

    Each return is tested against the next ``LINK_LOOKAHEAD`` returns in beam order (a few
    vector operations), and the clusters are the connected components of those links
    (:func:`_components`). Not runs of beam order: where a near obstacle occludes part of
    a far one, a clutter return beside the near one's edge links to it two beams on, and a run
    would take in the far obstacle's first return between them and so join the two obstacles
    into one cluster (Monte Carlo ``--sensor scan`` seed 38: a rock and the one behind it, one
    135 m ellipse whose zone led the vehicle into a third rock).
    """
    n = len(xy)
    rows, cols = [], []
    for step in range(1, min(LINK_LOOKAHEAD, n - 1) + 1):
        d = np.hypot(*(xy[step:] - xy[:-step]).T)
        gap = np.abs(beam[step:] - beam[:-step]).astype(np.float64)
        limit = link_distance(cluster_distance_m, beam_width_rad,
                              np.maximum(ranges[step:], ranges[:-step]), gap)
        ok = (d <= limit) & (gap <= MAX_BEAM_GAP)
        if step <= GRAZING_MAX_GAP:
            # a surface seen near grazing: one return every several beam spacings
            grazing = link_distance(cluster_distance_m, beam_width_rad,
                                    np.maximum(ranges[step:], ranges[:-step]), gap,
                                    GRAZING_BEAM_FACTOR)
            graze = (d <= grazing) & (gap <= GRAZING_MAX_GAP) & ~ok
            if graze.any():
                graze[_occlusion_jumps(xy, beam, np.flatnonzero(graze), step, d)] = False
            ok |= graze
        hit = np.flatnonzero(ok)
        rows.append(hit)
        cols.append(hit + step)
    return _components(n, np.concatenate(rows), np.concatenate(cols))


def _occlusion_jumps(xy: np.ndarray, beam: np.ndarray, i: np.ndarray, step: int,
                     d: np.ndarray) -> np.ndarray:
    """
    Return the links (i, i + step) among the grazing ones that are occlusion jumps (indices of i).

    See ``JUMP_STEP_RATIO``: both neighbouring steps (i - 1 -> i and j -> j + 1, each within
    ``MAX_BEAM_GAP`` beams) exist and are shorter than that fraction of the link ``d[i]``.
    """
    n = len(xy)
    j = i + step
    h, k = i - 1, j + 1
    ok = (h >= 0) & (k < n)
    i, j, h, k = i[ok], j[ok], h[ok], k[ok]
    near = ((beam[i] - beam[h] <= MAX_BEAM_GAP)
            & (np.hypot(*(xy[i] - xy[h]).T) < JUMP_STEP_RATIO * d[i]))
    far = ((beam[k] - beam[j] <= MAX_BEAM_GAP)
           & (np.hypot(*(xy[k] - xy[j]).T) < JUMP_STEP_RATIO * d[i]))
    return i[near & far]


def _components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """
    Return the connected components of the links (i, j) of n returns: the smallest index of each.

    Hooking and pointer jumping (Shiloach-Vishkin) in a few vector operations: each root
    points to the smallest root linked to it, then every pointer is followed to its root,
    until every link joins equal roots (pointers only decrease, so there is no cycle).
    ``scipy.sparse.csgraph.connected_components`` gives the same labels up to numbering but
    costs 3-4 times as much on these small graphs (~180 returns, ~400 links: 250-350 us
    against 80-130 us of CPU, measured on the 2-core machine under load), and the scan's
    whole extraction has 1 ms.
    """
    parent = np.arange(n)
    while True:
        pi, pj = parent[i], parent[j]
        differ = pi != pj
        if not differ.any():
            return parent
        np.minimum.at(parent, np.maximum(pi[differ], pj[differ]),
                      np.minimum(pi[differ], pj[differ]))
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def cluster_returns(xy: np.ndarray, ranges: np.ndarray, beam: np.ndarray,
                    beam_width_rad: float, *, cluster_distance_m: float,
                    min_points: int = 1) -> List[np.ndarray]:
    """
    Group returns into clusters.

    :param xy: (n, 2) world positions [m].
    :param ranges: (n,) ranges from the sonar [m].
    :param beam: (n,) beam indices in increasing order for a fan; all -1 for a point cloud.
    :param beam_width_rad: angular spacing of the beams [rad] (0 for a cloud: fixed distance).
    :param cluster_distance_m: linking distance at zero range [m] (> 0).
    :param min_points: smallest cluster kept.

    :return: Index arrays into ``xy``, one per kept cluster, ordered by their first index.
    """
    n = len(xy)
    if n == 0:
        return []
    if n == 1:
        return [np.array([0])] if min_points <= 1 else []
    if beam[0] >= 0:
        labels = _fan_labels(xy, ranges, beam, beam_width_rad, cluster_distance_m)
    else:
        reach = cluster_distance_m + LINK_BEAM_FACTOR * abs(beam_width_rad) * float(ranges.max())
        pairs = cKDTree(xy).query_pairs(reach, output_type='ndarray')
        if len(pairs) and beam_width_rad:
            d = np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)
            limit = link_distance(cluster_distance_m, beam_width_rad,
                                  np.maximum(ranges[pairs[:, 0]], ranges[pairs[:, 1]]), 1.0)
            pairs = pairs[d <= limit]
        if len(pairs) == 0:
            labels = np.arange(n)
        else:
            graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])),
                               shape=(n, n))
            _, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind='stable')
    sorted_labels = labels[order]
    cuts = np.flatnonzero(np.diff(sorted_labels)) + 1
    sizes = np.diff(np.concatenate([[0], cuts, [n]]))
    bounds = np.concatenate([[0], cuts])
    kept = [order[b:b + k] for b, k in zip(bounds.tolist(), sizes.tolist())
            if k >= max(1, min_points)]
    kept.sort(key=lambda g: int(g[0]))
    return kept

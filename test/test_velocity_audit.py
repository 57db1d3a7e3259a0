"""The obstacle velocities the guidance used against the true bodies' (sim.metrics)."""

import math
import os

from deepc_avoidance.sim.metrics import AUDIT_RANGE_M, VelocityAudit
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario, ObstacleSpec
from deepc_avoidance.types import Obstacle
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROCK = ObstacleSpec(1, 100.0, 0.0, 20.0, 5.0, 0.0)
MOVER = ObstacleSpec(2, 0.0, 60.0, 6.0, 6.0, 0.0, 0.6, -0.8)


def test_a_body_at_rest_given_a_speed_counts_as_made_a_mover():
    audit = VelocityAudit()
    for speed in (0.0, 0.2, 0.5, 1.5):      # the rock's track, its centre 3 m off the body
        audit.observe(0.0, 0.0, [Obstacle('sonar/1', 100.0, -8.0, 20.0, 5.0, 0.0, speed, 0.0)],
                      [ROCK, MOVER])
    f = audit.fields()
    assert f['still_fast_share'] == pytest.approx(0.5)          # 0.5 and 1.5 of four
    assert 0.5 < f['still_speed_p95'] <= 1.5
    assert f['mover_velocity_error_p50'] is None


def test_a_mover_is_measured_by_its_velocity_error():
    audit = VelocityAudit()
    audit.observe(0.0, 0.0, [Obstacle('sonar/2', 1.0, 61.0, 6.0, 6.0, 0.0, 0.9, -0.4)],
                  [ROCK, MOVER])
    assert audit.fields()['mover_velocity_error_p50'] == pytest.approx(0.5)   # (0.3, 0.4)
    assert audit.fields()['still_fast_share'] is None


def test_far_obstacles_and_false_tracks_are_not_sampled():
    audit = VelocityAudit()
    far = Obstacle('sonar/1', 100.0, 0.0, 20.0, 5.0, 0.0, 2.0, 0.0)
    audit.observe(100.0 + AUDIT_RANGE_M + 1.0, 0.0, [far], [ROCK])       # beyond the range
    audit.observe(0.0, 0.0, [Obstacle('sonar/3', 100.0, -11.0, 3.0, 3.0, 0.0, 2.0, 0.0)],
                  [ROCK])                                                # 6 m off the rock
    assert audit.fields() == {'still_fast_share': None, 'still_speed_p95': None,
                              'mover_velocity_error_p50': None}


def test_samples_are_taken_once_a_period():
    audit = VelocityAudit(period_s=1.0)
    due = [t / 10.0 for t in range(35) if audit.due(t / 10.0)]
    assert due == [0.0, 1.0, 2.0, 3.0]


def test_run_rows_carry_the_audit_of_raw_scans_and_of_the_obstacle_list():
    # A crossing mover seen exactly by the obstacle-list sonar: its velocity is the true one.
    # The library's rock seen edge-on with raw scans: the centre of what the sonar sees slides
    # along the rock as the vehicle passes, and the guidance's fit of the published centres
    # gives the rock a speed (issue 17; docs/METHOD.md).
    mover = run_offline(load_scenario(os.path.join(HERE, '..', 'config', 'scenarios',
                                                   'crossing_mover.yaml')), 'geometric').row
    assert mover['mover_velocity_error_p50'] == pytest.approx(0.0, abs=0.05)
    edge = run_offline(load_scenario(os.path.join(HERE, '..', 'config', 'scenarios',
                                                  'scan_rock_edge_on.yaml')), 'geometric').row
    assert 0.0 < edge['still_fast_share'] < 1.0
    assert math.isfinite(edge['still_speed_p95']) and edge['mover_velocity_error_p50'] is None


def test_the_summary_gives_the_mean_share_with_raw_scans():
    from deepc_avoidance.evaluation.tables import summarize, summary_cells

    def row(share, scenario):
        return {'scenario': scenario, 'method': 'geometric', 'reached': True,
                'collision': False, 'failure': None, 'near_misses': 0, 'side_switches': 0,
                'max_abs_turn_rate': 0.1, 'path_length': 100.0, 'false_tracks': 0,
                'duration': 600.0, 'still_fast_share': share}

    (s,) = summarize([row(0.1, 'a'), row(0.3, 'b'), row(None, 'c')])
    assert s['still_fast_share'] == pytest.approx(0.2)
    header, cells = summary_cells([s])
    assert cells[0][header.index('still v > 0.3')] == '0.200'

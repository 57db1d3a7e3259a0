"""Faults on the inputs (sim/faults.py): the links, the scenario key, the loop under them."""

import dataclasses
import os
import random

from deepc_avoidance.sim.faults import (fault_option, FaultSpec, FaultyLink, LinkFaults, Outage,
                                        overlay_faults, parse_faults)
from deepc_avoidance.sim.runner import run_offline
from deepc_avoidance.sim.scenario import load_scenario, parse_scenario, ScenarioError
import pytest

SCENARIOS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config',
                         'scenarios')
LOSSY = LinkFaults(drop=0.3, jitter_s=0.2, duplicate=0.05, reorder=0.05)


def _flow(faults, n=4000, period_s=0.05, outages=(), seed=1):
    """Send n numbered messages every period_s; return [(delivery time, number)]."""
    link = FaultyLink(faults, random.Random(seed), outages)
    got = []
    for k in range(n):
        t = k * period_s
        link.send(t, k)
        got += [(t, m) for m in link.due(t)]
    got += [(n * period_s + 10.0, m) for m in link.due(n * period_s + 10.0)]
    return link, got


def test_drop_delay_jitter_duplicates_and_reordering_are_as_asked():
    link, got = _flow(LOSSY)
    numbers = [m for _, m in got]
    distinct = set(numbers)
    assert abs(1.0 - len(distinct) / 4000 - 0.3) < 0.03          # 30 % lost
    assert link.dropped == 4000 - len(distinct)
    assert 0.03 < (len(numbers) - len(distinct)) / len(distinct) < 0.07   # 5 % twice
    late = sorted(t - m * 0.05 for t, m in got if t < 4000 * 0.05)
    assert late[0] >= -1e-9                                       # never before it was sent
    # jitter 0.2 s, seen at the next 0.05 s step; held-back (reordered) ones wait for the next
    # message that is not lost
    assert late[int(0.95 * len(late))] <= 0.2 + 0.05 + 1e-9 and late[-1] < 1.0
    out_of_order = sum(1 for a, b in zip(numbers, numbers[1:]) if b < a)
    assert out_of_order > 0.05 * len(numbers)                     # jitter > period + reorder
    _, again = _flow(LOSSY)
    assert again == got                                          # seeded: deterministic
    _, other = _flow(LOSSY, seed=2)
    assert other != got


def test_reorder_alone_swaps_a_message_with_the_next_and_a_fixed_delay_shifts():
    _, got = _flow(LinkFaults(reorder=0.1), n=1000)
    numbers = [m for _, m in got]
    assert sorted(numbers) == list(range(1000))                  # nothing lost or doubled
    swaps = [(a, b) for a, b in zip(numbers, numbers[1:]) if b < a]
    assert 50 < len(swaps) < 150 and all(a == b + 1 for a, b in swaps)
    _, got = _flow(LinkFaults(delay_s=0.5), n=100)
    assert [m for _, m in got] == list(range(100))
    assert all(abs(t - m * 0.05 - 0.5) < 0.05 + 1e-9 for t, m in got if t < 100 * 0.05)


def test_sonar_outage_loses_every_message_of_its_window_only():
    link, got = _flow(LinkFaults(), n=2000, outages=(Outage(20.0, 20.0),))
    times = [m * 0.05 for _, m in got]
    assert not [t for t in times if 20.0 <= t < 40.0]
    assert link.dropped == 400 and len(got) == 1600


def test_faults_key_is_parsed_and_unknown_or_bad_keys_are_named():
    spec = parse_faults({'seed': 3, 'odom': {'drop': 0.3, 'jitter': 0.2},
                         'sonar': {'duplicate': 0.05, 'reorder': 0.05, 'delay': 0.1},
                         'sonar_outages': [{'start': 40, 'duration': 20}]})
    assert spec.odom == LinkFaults(drop=0.3, jitter_s=0.2) and spec.seed == 3
    assert spec.sonar == LinkFaults(delay_s=0.1, duplicate=0.05, reorder=0.05)
    assert spec.sonar_outages == (Outage(40.0, 20.0),) and spec.active
    assert not FaultSpec().active
    base = {'vehicle': {'x': 0.0, 'y': 0.0}, 'goal': {'x': 100.0, 'y': 0.0}}
    for faults, named in (({'odom': {'lose': 0.3}}, 'faults.odom.lose'),
                          ({'gps': {}}, 'faults.gps'),
                          ({'odom': {'drop': 1.0}}, 'faults.odom.drop'),
                          ({'sonar': {'jitter': -0.1}}, 'faults.sonar.jitter'),
                          ({'sonar': {'duplicate': 'often'}}, 'faults.sonar.duplicate'),
                          ({'sonar_outages': [{'start': 1.0}]}, 'duration'),
                          ({'sonar_outages': [{'start': 1, 'duration': 2, 'x': 1}]},
                           'faults.sonar_outages[0].x')):
        with pytest.raises(ScenarioError, match=named.replace('[', r'\[').replace(']', r'\]')):
            parse_scenario(dict(base, faults=faults))


def test_closed_loop_under_lossy_links_reaches_the_goal_without_collision():
    clean = load_scenario(os.path.join(SCENARIOS, 'crossing_mover.yaml'))
    lossy = load_scenario(os.path.join(SCENARIOS, 'crossing_mover_faults.yaml'))
    assert lossy.faults.odom == LOSSY and lossy.faults.sonar == LOSSY
    base = run_offline(clean)
    run = run_offline(lossy)
    counts = run.fault_counts
    assert counts['odom_dropped'] > 0.25 * counts['odom_sent']   # the faults really acted
    assert counts['sonar_dropped'] > 0.2 * counts['sonar_sent']
    assert counts['odom_duplicated'] > 0 and counts['odom_reordered'] > 0
    assert run.row['collision'] is False and run.row['reached'] is True
    assert abs(run.row['time_to_goal'] - base.row['time_to_goal']) < 5.0
    assert run.row['min_clearance'] > 0.5 * base.row['min_clearance']


def test_twenty_seconds_without_sonar_on_the_approach_is_flown_on_obstacle_memory():
    scenario = load_scenario(os.path.join(SCENARIOS, 'sonar_outage_approach.yaml'))
    (outage,) = scenario.faults.sonar_outages
    assert outage.duration_s == 20.0
    run = run_offline(scenario)
    assert run.fault_counts['sonar_dropped'] >= 20.0 * scenario.sonar.rate_hz
    assert run.row['collision'] is False and run.row['reached'] is True
    # The same outage with an obstacle memory shorter than the outage: the rock is forgotten
    # mid-approach, and the guidance steers as if the way were clear (the memory is what
    # keeps the vehicle off it).
    forgetful = run_offline(scenario, session_overrides={'obstacle_memory_s': 5.0})
    assert forgetful.row['min_clearance'] < run.row['min_clearance']


def test_same_faults_same_run():
    scenario = load_scenario(os.path.join(SCENARIOS, 'crossing_mover_faults.yaml'))
    a, b = run_offline(scenario, seed=4), run_offline(scenario, seed=4)
    assert a.x_m == b.x_m and a.fault_counts == b.fault_counts
    c = run_offline(dataclasses.replace(scenario, faults=dataclasses.replace(
        scenario.faults, seed=9)), seed=4)
    assert c.fault_counts != a.fault_counts


def test_command_line_faults_set_both_links_or_one_and_overlay_keeps_the_rest():
    raw = fault_option('drop=0.3,jitter=0.2,sonar.duplicate=0.05,outage=45:20,seed=3')
    assert raw == {'odom': {'drop': 0.3, 'jitter': 0.2},
                   'sonar': {'drop': 0.3, 'jitter': 0.2, 'duplicate': 0.05},
                   'sonar_outages': [{'start': 45, 'duration': 20}], 'seed': 3}
    base = FaultSpec(odom=LinkFaults(delay_s=0.1, drop=0.1), sonar_outages=(Outage(5.0, 1.0),))
    spec = overlay_faults(base, raw)
    assert spec.odom == LinkFaults(drop=0.3, delay_s=0.1, jitter_s=0.2)   # delay kept
    assert spec.sonar == LinkFaults(drop=0.3, jitter_s=0.2, duplicate=0.05)
    assert spec.sonar_outages == (Outage(5.0, 1.0), Outage(45.0, 20.0)) and spec.seed == 3
    assert overlay_faults(base, fault_option('reorder=0.1')).seed == base.seed
    for text, word in (('lose=0.3', 'faults.odom.lose'), ('drop=1', 'faults.odom.drop'),
                       ('gps.drop=0.1', 'faults.gps.drop'), ('jitter=fast', 'faults.odom.jitter'),
                       ('outage=45', 'START:DURATION'), ('drop', 'KEY=VALUE'), (' , ', 'no KEY'),
                       ('seed=-1', 'faults.seed')):
        with pytest.raises(ValueError, match=word.replace('.', r'\.')):
            fault_option(text)

"""Monte Carlo seeds that once collided: each began with the zones changing under the vehicle."""

import json
import os
import subprocess
import sys

from deepc_avoidance.scenario_gen import generate_scenario
from deepc_avoidance.sim.runner import run_offline
from numpy._core._multiarray_umath import __cpu_features__
import pytest

# Seeds 46-926 collided before the four measures of docs/METHOD.md ("When the zones change
# around the vehicle"); 33, 336, 725 and 38, 612, 855 collided with only one of the two ways out
# of an opened common zone (always on toward the goal / always out by the exit point).
SEEDS = (33, 38, 46, 140, 302, 311, 312, 336, 449, 612, 725, 855, 926)


@pytest.mark.parametrize('seed', SEEDS)
def test_former_collision_seed_is_flown_clear(seed):
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed).row
    assert row['reached']
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0


def test_noisy_sonar_rock_does_not_grow_its_zone_over_the_vehicle():
    # noisy_sonar (1 m sonar noise, 20 % dropouts) with the saturation at 0.5 rad/s: the 5 s
    # velocity fit alone gave the first rock 0.3 m/s at t = 63.5 s, its zone grew 3.7 m over
    # the vehicle passing on the boundary, and r reached 0.29 rad/s. With the better of the
    # 5 s and 16 s fits the zone stays put: the vehicle comes within 1.6 m of the 11.6 m
    # margin at most (measured 11.6 m clearance) and r stays within the design rate.
    from deepc_avoidance.evaluation.tasks import with_turn_rate
    from deepc_avoidance.sim.scenario import load_scenario
    import math
    import os
    path = os.path.join(os.path.dirname(__file__), '..', 'config', 'scenarios', 'noisy_sonar.yaml')
    result = run_offline(with_turn_rate(load_scenario(path), 0.5), 'geometric', seed=0)
    assert result.row['reached'] and not result.row['collision']
    assert result.row['min_clearance'] > 10.0
    assert max(abs(r) for r in result.turn_rate_radps) <= 0.1 + 1e-9
    assert all(math.isfinite(r) for r in result.turn_rate_radps)


@pytest.mark.parametrize('seed', (11, 33, 38, 53, 189, 12, 88))
def test_former_raw_scan_collision_seed_is_flown_clear(seed):
    # benchmark --random 1 --seed S --sensor scan (sonar noise seed S, as the Monte Carlo flies
    # it). 11, 33 and 38 collided (11: -2.4 m, 33: clearance 1.4 m, 38: -8.0 m) until the
    # clusters were the connected components of their links and a view ending at a nearer
    # cluster's shadow was cut (perception.clusters, perception.pipeline.shadowed_edges);
    # without the shadow rule they collide again (-2.4, -15.7, -7.6 m). Seed 38 flown from the
    # library's scan_mc_38 (noise seed 0) is on a knife edge (it collides with numpy's AVX-512
    # kernels): a non-strict xfail there.
    # 53 and 189 collided (clearance 0.4 m, -0.1 m) after a common zone of the same members
    # grew over the vehicle (53: by up to 53 m in its first 30 s; 189: by 0.5 m at t = 108 s,
    # beside the rock it then grazed) and was not opened: its escape (radial from the nearest
    # member) led toward another member. Such a zone is now opened like one that forms around
    # the vehicle (guidance.opening); without that both collide again.
    # 12 and 88 collided (-2.7 m, -9.2 m) after a radial escape from a zone that grew over
    # the vehicle aimed it at a rock tracked for 40-60 s; the escape now goes round the next
    # zone (guidance.evaluator.escape_around; flown clear by 21.2 m and 17.0 m).
    # 189 is not reached since session 21's tracker fixes (2506970): it stays clear (54 m)
    # but ends beside its goal, which a zone covers -- a loss of reach, not of safety.
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed, sensor='scan').row
    assert row['reached'] == (seed != 189)
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0


def test_a_common_zone_whose_boundary_jitters_over_the_vehicle_stays_closed():
    # benchmark --random 1 --seed 137 --currents --vehicle-turn-rate 0.5 (sonar noise seed 137,
    # as the Monte Carlo flies it): the vehicle rode the tangent of a common zone of four
    # members 0.1-0.8 m outside it; a rebuild moved the boundary 0.11 m over the vehicle, which
    # opened the zone as one grown over the vehicle (guidance.opening): it went on between the
    # members, into the seam of two overlapping ones, and collided (clearance 1.1 m). Growth
    # of less than GROWN_OVER_M is jitter of the tracks' fits and leaves the zone closed
    # (flown clear by 13.5 m, as before the grown-over rule).
    from deepc_avoidance.evaluation.tasks import with_turn_rate
    from deepc_avoidance.scenario_gen import generate_current_scenario
    scenario = with_turn_rate(generate_current_scenario(137), 0.5)
    row = run_offline(scenario, 'geometric', seed=137).row
    assert row['reached']
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length


@pytest.mark.parametrize('seed', (280, 691, 78, 165, 186, 187, 64, 182, 191, 775, 646, 753, 345))
def test_scan_seed_whose_collision_came_from_the_perception_is_flown_clear(seed):
    # benchmark --random 1000 --sensor scan at 9ae8505 (seeds 280 and 691 were strict xfails
    # there), 5f1645c and ceabe24, and the scan Monte Carlo 0-199 while the fixes of sessions
    # 20 and 21 went in; each traced tick by tick to the tracks (docs/METHOD.md, "What the raw
    # sonar got wrong"). Session 20:
    # 691: a rock's edge and the rock 25 m behind it joined by a grazing link, the pair's
    #   60-160 m ellipse every other scan (perception.clusters, JUMP_STEP_RATIO): -2.75 m;
    # 280: a track created from a cut view took 1.5 m/s from its centre (tracks, placed): 2.0 m;
    # 78: a crossing rock hit by cut views only lost its velocity as the history aged out, and
    #   stayed 25 m behind (round bodies age against their newest position): -1.0 m;
    # 165: a 35 x 27 m rock tracked as a 27.6 m circle, returns 10.7 m outside it (the extent
    #   grows to contain a hit's returns, cover_factor): 0.07 m; with the rock's extent grown
    #   the common zone of it and its neighbour covers the goal, so the vehicle loiters beside
    #   it (reached on 9ae8505, through the part of the rock the circle left out);
    # 186, 187: movers seen in cut views only were never confirmed: -3.3 m, -2.3 m.
    # Session 21:
    # 64: the vehicle beside a 19 m rock saw a patch of it, a 0.7 m circle, and the track's
    #   centre jumped 18 m onto the vehicle (PARTIAL_VIEW_RATIO): -7.4 m;
    # 64: the gate took a long track's semi-major axis for every bearing, and a 67 x 14 m
    #   track took a rock 82 m off across its short axis (radius_along);
    # 182 (1.0 m), 191 (1.5 m): not traced, they collided again without those two rules;
    # 775 (646 not traced): a cut-only track took its largest cut view, 72 m for a 32 m rock;
    # 753: one 104 m view of a 21 m rock stayed the extent for the window (_largest): -12 m;
    # 345: a rock's aged history gave it 2.6 m/s under cut views, its prediction went 34 m
    #   off and a ghost cut-only track jumped with each view; the guidance's fit of those
    #   jumps stretched its zone 60 m onto the vehicle: 1.7 m, then -4.8 m.
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed, sensor='scan').row
    assert row['reached'] == (seed != 165)
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0


@pytest.mark.parametrize('seed', (338, 425, 673, 960))
def test_scan_seed_that_collided_inside_overlapping_zones_is_flown_clear(seed):
    # benchmark --random 1000 --sensor scan at 2506970 (session 21's tracker): each collided
    # inside the member zones of an opened common zone (338: 2.4 m, 425: 2.8 m, 673: -2.3 m,
    # 960: -5.1 m; a collision is a clearance below L/2 = 2.9 m). 425 and 960 were inside two
    # overlapping members at once, where eqs. (15)-(17) blend the two fields half and half:
    # in 960 the two radial escapes (eq. 2) nearly cancelled and the rest pointed at the
    # mover; in 425 the blend led on deeper into the zone of the rock it grazed. 673 was
    # inside two when its latched turn began and went on deeper into one; 338 is not traced
    # past a latched turn inside a member. The field now never leads deeper into a zone the
    # vehicle is inside (guidance.evaluator.not_deeper); without it all four collide again.
    # 960's zone was also a perception defect: a 24 x 17 m mover seen in cut views only,
    # tracked without a velocity and 13-15 m behind it (not fixed; flown clear by 4.8 m).
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed, sensor='scan').row
    assert row['reached']
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length / 2.0


def test_scan_seed_that_went_on_into_a_seam_it_could_not_see_coming_is_flown_clear():
    # benchmark --random 1000 --sensor scan at 91396f4: seed 663 collided (-6.2 m). A rock
    # field with a mover beside it opened around the vehicle at t = 33.5 s and going on was
    # predicted clear (2.1 m); a group with a mover near it was never checked again. Its tracks
    # grew and closed in (a track over two touching rocks, 75 x 46 m, beside a 19.5 m rock),
    # and the vehicle went on into the seam of their zones, where no turn was left (the latch
    # took the turn through the rock). Going on is now predicted again every ROUTE_RECHECK_M
    # and given up for the exit point when it leads into a member zone and the exit does not
    # (guidance.opening._exit_now_better; at t = 49 s: going on -13.1 m, the exit 16.1 m).
    scenario = generate_scenario(663)
    row = run_offline(scenario, 'geometric', seed=663, sensor='scan').row
    assert row['reached']
    assert not row['collision']
    assert row['min_clearance'] > scenario.vehicle.length


# The collisions left in `benchmark --random 1000 --sensor scan` (geometric, 0.1 rad/s) since
# session 22 (91396f4; 663 is flown clear since, test above), flown as the Monte Carlo flies
# them (sonar noise seed = scenario seed). Strict xfails: known defects of issue 17
# (docs/METHOD.md, "What the raw sonar got wrong"), reported, not loosened; the day one flies
# clear the test says so and the seed moves to the tests above. Measured on the CI host
# (x86-64-v3, numpy without AVX-512 -- the same clearances with
# NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"); another CPU's last-bit differences may fly a
# seed otherwise (cf. the library's scan_mc_38).
STILL_COLLIDING = {
    574: 'a 27 x 20 m rock seen from one side gave circles centred 17 m from its later '
         'reflected ellipses; the velocity fit through both kinds of centre gave the still rock '
         '2.2 m/s, and the escape from its stretched zone led into it (-18.8 m)',
    576: "inside the 142 x 53 m zone of a track over several rocks and a rock's zone, the "
         'direction allowed between the two outward normals (not_deeper) is a narrow wedge, '
         'and G jumps from one edge of it to the other (-9.0 m)',
    671: "a still track's union centre jumps; flown clear only with the union-centre hold "
         'that was not kept (session 21) (-7.7 m)',
    765: 'inside the zones of a 100 m track of three touching rocks and of a 9 m rock at once: '
         'the blended escape asks for a turn whose 20 m circle sweeps across the nearer rock, '
         'and the short way was taken (-4.9 m)',
}


@pytest.mark.parametrize('seed', [pytest.param(s, marks=pytest.mark.xfail(
    strict=True, reason='KNOWN DEFECT (issue 17): ' + why)) for s, why in STILL_COLLIDING.items()])
def test_scan_seed_still_colliding_is_a_known_defect(seed):
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed, sensor='scan').row
    assert not row['collision'], f"collided, clearance {row['min_clearance']:.2f} m"
    assert row['min_clearance'] > scenario.vehicle.length / 2.0


# Two more collisions of the scan Monte Carlo that depend on the floating-point kernels numpy
# picks for the CPU (found 24 December on an AMD EPYC with AVX-512, 6 collisions in the 1000
# seeds instead of 4; the rows of the code before and after that day's commits identical).
# Where numpy runs its AVX-512 kernels (``AVX512_SKX``) they collide: strict xfails, known
# defects of issue 17, causes not yet traced. Without those kernels (a CPU without AVX-512, or
# NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL") the last-bit differences fly them clear
# (10.3 m and 13.7 m), and that must stay so: on an AVX-512 CPU that flight is run in a
# subprocess with those kernels disabled, so both branches are tested there.
AVX512_KERNELS = bool(__cpu_features__.get('AVX512_SKX'))
AVX512_ONLY_COLLISIONS = {
    695: 'with AVX-512 kernels: -9.0 m at t = 160.1 s',
    953: 'with AVX-512 kernels: 2.3 m < L/2 at t = 108.1 s',
}
_FLY = (
    'import json, sys\n'
    'from deepc_avoidance.scenario_gen import generate_scenario\n'
    'from deepc_avoidance.sim.runner import run_offline\n'
    'seed = int(sys.argv[1])\n'
    "row = run_offline(generate_scenario(seed), 'geometric', seed=seed, sensor='scan').row\n"
    "print(json.dumps({k: row[k] for k in ('collision', 'min_clearance')}))\n")


def _scan_row_without_avx512(seed):
    if not AVX512_KERNELS:
        row = run_offline(generate_scenario(seed), 'geometric', seed=seed, sensor='scan').row
        return row['collision'], row['min_clearance']
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES='X86_V4 AVX512_ICL')
    out = subprocess.run([sys.executable, '-c', _FLY, str(seed)], env=env, check=True,
                         capture_output=True, text=True, timeout=600).stdout
    row = json.loads(out.strip().splitlines()[-1])
    return row['collision'], row['min_clearance']


@pytest.mark.parametrize('seed', sorted(AVX512_ONLY_COLLISIONS))
def test_scan_seed_flies_clear_without_avx512_kernels(seed):
    collision, clearance = _scan_row_without_avx512(seed)
    assert not collision, f'collided, clearance {clearance:.2f} m'
    assert clearance > generate_scenario(seed).vehicle.length


@pytest.mark.parametrize('seed', [pytest.param(s, marks=pytest.mark.xfail(
    strict=True, reason='KNOWN DEFECT (issue 17): ' + why))
    for s, why in sorted(AVX512_ONLY_COLLISIONS.items())])
def test_scan_seed_with_avx512_kernels_is_a_known_defect(seed):
    if not AVX512_KERNELS:
        pytest.skip('numpy runs no AVX-512 kernels on this CPU')
    scenario = generate_scenario(seed)
    row = run_offline(scenario, 'geometric', seed=seed, sensor='scan').row
    assert not row['collision'], f"collided, clearance {row['min_clearance']:.2f} m"
    assert row['min_clearance'] > scenario.vehicle.length / 2.0

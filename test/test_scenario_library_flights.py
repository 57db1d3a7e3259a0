"""
Every library scenario flown offline by every method, judged by the benchmark's own verdict.

Each (scenario, method) pair goes through ``evaluation.tasks.run_task`` (the benchmark's run:
``sim.runner.run_offline``, the scenario's own sensor, seed 0) and its row is judged by
``evaluation.verdict.expectation_problems`` against the scenario's ``expect``. A pair that does
not meet its ``expect`` today is listed in ``KNOWN_MISSES`` with the reason: it is a strict
xfail, so it is reported, not loosened, and the day it is fixed the test says so (XPASS fails).
Measured on the 2-core machine at load 7: 207 s wall, 83 s CPU for the 33 scenarios and all
four methods (at load 3, 28 scenarios: 86 s wall, 68 s CPU); scan_* and trap_* are the slow
ones, 1-2.5 s of CPU a run, the rest 0.1-0.4 s.
"""

import glob
import os

from deepc_avoidance.evaluation.tasks import run_task, Task
from deepc_avoidance.evaluation.verdict import expectation_problems
from deepc_avoidance.sim.scenario import load_scenario
from deepc_avoidance.types import BENCHMARK_METHODS
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
FILES = sorted(glob.glob(os.path.join(HERE, '..', 'config', 'scenarios', '*.yaml')))

PERCEPTION_DEFECT = ('finding: the raw-scan perception gives the long walls spurious speeds, '
                     'the group is not taken as static and the vehicle leaves through a corner '
                     'seam (KNOWN DEFECT in the scenario description)')
SCAN_MC_DEFECT = ('KNOWN DEFECT (issue 17), on a knife edge: flown with the raw-scan sonar '
                  'from this file (noise seed 0), a mover passing through a rock is tracked as '
                  'one body with a 64 m back-side ellipse; the common zone it forms around the '
                  'vehicle is opened, the turn to its way out carries the vehicle into a rock '
                  'zone and the half-and-half escape inside two member zones leads over that '
                  'rock (t = 67.7 s, clearance 0.2 m, 0.1 m) where numpy uses its AVX-512 '
                  'kernels; without them (NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL", or a '
                  'CPU without AVX-512) the last-bit differences give a clear flight (6.3 m)')
# Pairs whose outcome depends on the floating-point kernels numpy picks for the CPU: a
# non-strict xfail (reported as xfailed or xpassed), not a pass either way.
PLATFORM_DEPENDENT = {('scan_mc_38', 'geometric'), ('scan_mc_38', 'geometric_2005')}
DIPOLE_BASELINE = 'finding: the dipole baseline (paper §2.1) collides here'
APF_BASELINE = 'finding: the artificial-potential-field baseline collides here'
KNOWN_MISSES = {
    ('scan_trap_u140', 'dipole'): PERCEPTION_DEFECT,
    ('scan_trap_u140', 'apf'): PERCEPTION_DEFECT + ' (apf since session 20: -2.0 m; a wall '
                                                   'track at a median 1.06 m/s)',
    ('symmetric_axis', 'dipole'): DIPOLE_BASELINE + ' (the symmetric case: on the axis)',
    ('trap_late', 'dipole'): DIPOLE_BASELINE + ' (a dead end seen late)',
    ('trap_narrow_channel', 'apf'): APF_BASELINE + ' (in the channel of a long U, -2.2 m)',
    ('scan_mc_38', 'geometric'): SCAN_MC_DEFECT,
    ('scan_mc_38', 'geometric_2005'): SCAN_MC_DEFECT,
}


def _cases():
    for path in FILES:
        name = os.path.splitext(os.path.basename(path))[0]
        for method in BENCHMARK_METHODS:
            marks = []
            if (name, method) in KNOWN_MISSES:
                marks.append(pytest.mark.xfail(strict=(name, method) not in PLATFORM_DEPENDENT,
                                               reason=KNOWN_MISSES[(name, method)]))
            yield pytest.param(path, method, id=f'{name}-{method}', marks=marks)


def test_the_library_is_flown_whole():
    names = {os.path.splitext(os.path.basename(p))[0] for p in FILES}
    assert len(FILES) >= 13
    assert {n for n, _ in KNOWN_MISSES} <= names
    assert PLATFORM_DEPENDENT <= set(KNOWN_MISSES)


@pytest.mark.parametrize('path, method', list(_cases()))
def test_scenario_meets_its_expect(path, method):
    scenario = load_scenario(path)
    _, row, _ = run_task(Task(0, scenario, method))
    assert row['steps'] > 0 and not str(row['failure'] or '').startswith('error'), row['failure']
    assert expectation_problems(row, scenario) == [], row['failure']
    assert row['as_expected'] is True
    assert row['goal_required'] == scenario.expect.reached
    if scenario.expect.reached:
        assert row['time_to_goal'] is not None and row['time_to_goal'] <= scenario.max_time

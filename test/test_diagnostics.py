"""The /diagnostics rules and key names (diagnostics.py)."""

from deepc_avoidance import diagnostics as D
from deepc_avoidance.session import GuidanceSession
from deepc_avoidance.types import GuidanceOutput


def test_levels_and_messages_of_the_states():
    assert D.status('no_odom', None, age_s=None, loitering=False, last_error='') == (
        D.ERROR, 'no odometry received')
    assert D.status('stale_odom', None, age_s=2.5, loitering=False, last_error='')[1] == (
        'odometry stale (2.50 s old)')
    assert D.status('error', None, age_s=None, loitering=False, last_error='') == (
        D.ERROR, 'guidance step failed: bad clock')
    goal_zone = GuidanceOutput((1.0, 0.0), 0.0, 0.0, 0.0, 1, False, True, None, 1.0)
    assert D.status('ok', goal_zone, age_s=0.1, loitering=True, last_error='') == (
        D.WARN, 'goal inside a safety zone: loitering beside it')
    assert D.loiter_text(None) == D.NONE and D.fmt(float('nan')) == D.NOT_AVAILABLE
    assert 'clockwise' in D.loiter_text((1.0, 2.0, 20.0, -1.0))


def test_the_session_fills_every_key_constant():
    level, message, values = GuidanceSession().diagnostics(0.0)
    assert (level, message) == (D.ERROR, 'no odometry received')
    keys = [getattr(D, name) for name in dir(D) if name.isupper() and isinstance(
        getattr(D, name), str) and name not in ('NONE', 'NOT_AVAILABLE', 'NO',
                                                'REJECTED_PREFIX', 'LAST_ERROR',
                                                'LIFECYCLE')]   # LIFECYCLE: the node's
    assert set(keys) <= set(values)
    assert values[D.COMPUTE_TIME_US] == D.NOT_AVAILABLE and values[D.STATE] == 'no_odom'


def test_a_trapped_vehicle_is_a_warning_that_says_why():
    level, message = D.status('ok', None, age_s=0.1, loitering=False, last_error='',
                              trapped='no way out of merged:1+2+3+4')
    assert level == D.WARN and message == 'trapped: no way out of merged:1+2+3+4'
    assert D.status('ok', None, age_s=0.1, loitering=False, last_error='') == (D.OK, 'guiding')

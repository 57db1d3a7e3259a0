"""The launch-argument values both launch files share (deepc_avoidance.launch_args)."""

import math

from deepc_avoidance import launch_args
import pytest


@pytest.mark.parametrize('text, value', [('true', True), (' Yes ', True), ('1', True),
                                         ('FALSE', False), ('no', False), ('0', False)])
def test_booleans_are_read_in_any_case(text, value):
    assert launch_args.boolean('respawn', text) is value


@pytest.mark.parametrize('text', ['', 'on', 'treu', '2'])
def test_a_bad_boolean_is_refused_naming_the_argument(text):
    with pytest.raises(ValueError, match=r'^use_sim_time must be true or false, got'):
        launch_args.boolean('use_sim_time', text)


def test_respawn_and_its_delay():
    assert launch_args.respawn('true', '2.5') == (True, 2.5)
    assert launch_args.respawn('false', '0') == (False, 0.0)
    for bad in ('-1', 'nan', 'soon', ''):
        with pytest.raises(ValueError, match=r'^respawn_delay must be a number >= 0'):
            launch_args.respawn('true', bad)
    assert not math.isnan(launch_args.respawn('true', '1e3')[1])


def test_goal_durability_defaults_and_refuses():
    assert launch_args.goal_durability('') is None
    assert launch_args.goal_durability('', 'volatile') == 'volatile'
    assert launch_args.goal_durability('transient_local', 'volatile') == 'transient_local'
    with pytest.raises(ValueError, match=r'^goal_durability must be one of volatile, '
                                         r'transient_local, got .latched.'):
        launch_args.goal_durability('latched')

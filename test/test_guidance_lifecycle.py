"""
guidance_node as a managed node: what each lifecycle state publishes, and failing transitions.

The DDS tests start the INSTALLED node with ``autostart:=false`` and drive it through the
``lifecycle_msgs`` services from a test node (the same services ``ros2 lifecycle set`` calls;
the command line itself is exercised in ``test_ros2_tools.py``). The last test builds the node
in-process to make a transition fail on purpose.
"""

import math
import os
import time

from dds_domain import claim_domain
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
import pytest
import rclpy
from rclpy.context import Context
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from ros_helpers import goal_msg, marker, marker_array
from test_guidance_node import Harness, R_ZONE_M, tangent_course

RATE_HZ = 2.0                    # a long guidance period makes "within one period" meaningful
PERIOD_S = 1.0 / RATE_HZ
POSE = (0.0, 3.0, 0.0, 2.0)
SETPOINTS = ('course', 'turn_rate', 'gradient', 'cmd_vel', 'markers')


@pytest.fixture(scope='module', autouse=True)
def localhost_discovery():
    """Discovery on this machine only (for the test's own participants too)."""
    old = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    yield
    if old is None:
        del os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']
    else:
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = old


def call(h: Harness, srv_type, name: str, request):
    """Call a service of /guidance_node from the test node; return the response."""
    client = h.node.create_client(srv_type, f'/guidance_node/{name}')
    assert client.wait_for_service(timeout_sec=10.0), name
    future = client.call_async(request)
    h.executor.spin_until_future_complete(future, timeout_sec=10.0)
    h.node.destroy_client(client)
    assert future.done(), name
    return future.result()


def state(h: Harness) -> str:
    """Return the node's lifecycle state label (lifecycle_msgs/srv/GetState)."""
    return call(h, GetState, 'get_state', GetState.Request()).current_state.label


def transition(h: Harness, transition_id: int) -> bool:
    """Request a lifecycle transition by id; return whether it succeeded."""
    request = ChangeState.Request()
    request.transition.id = transition_id
    return call(h, ChangeState, 'change_state', request).success


def setpoints_after(h: Harness, t_s: float) -> list:
    """Return the setpoint/marker messages received after monotonic time ``t_s``."""
    return [(name, t) for name in SETPOINTS for t, _ in h.got[name] if t > t_s]


@pytest.mark.integration
def test_lifecycle_states_publish_what_the_contract_says():
    h = Harness({'autostart': 'false', 'rate_hz': RATE_HZ, 'odom_timeout': 1.0,
                 'diagnostics_period': 0.5, 'method': 'geometric_2005',
                 'markers_rate_hz': 5.0}, configured=False)
    try:
        assert state(h) == 'unconfigured'
        level, message, values = h.diagnostics(keep_odom=False)
        assert message == 'unconfigured' and values['lifecycle'] == 'unconfigured'

        # inactive: inputs are taken (memory current), nothing but diagnostics is published
        assert transition(h, Transition.TRANSITION_CONFIGURE)
        assert state(h) == 'inactive'
        h.spin(3.0, until=lambda: h.pub_odom.get_subscription_count() > 0
               and h.pub_goal.get_subscription_count() > 0)
        t = h.now_s()
        h.pub_obstacles.publish(marker_array(marker(t, 'sonar', 1, 100.0, 0.0, 20.0)))
        h.pub_goal.publish(goal_msg(t, 300.0, 0.0))
        h.pose = POSE
        h.clear()
        h.spin(1.5, odom=POSE)
        assert setpoints_after(h, 0.0) == []
        level, message, values = h.diagnostics()
        assert message.startswith('inactive') and values['lifecycle'] == 'inactive'
        assert values['obstacles tracked'] == '1'
        assert float(values['odometry age [s]']) < 0.5

        # activate: the first setpoint within one guidance period, on the inputs of before
        h.clear()
        sent = time.monotonic()
        assert transition(h, Transition.TRANSITION_ACTIVATE)
        h.spin(2.0 * PERIOD_S, odom=POSE, until=lambda: h.got['course'])
        assert h.got['course'], 'no setpoint after activation'
        first_s = h.got['course'][0][0] - sent
        assert first_s < PERIOD_S, first_s
        expected = tangent_course((0.0, 3.0), (100.0, 0.0), R_ZONE_M)
        assert h.got['course'][0][1].data == pytest.approx(expected, abs=1e-6)
        # the activation's own diagnostics tell the state of its first step: odometry was
        # fresh, so no ERROR "no odometry received" (a mission layer would count it a fault)
        h.spin(1.0, odom=POSE, until=lambda: h.got['diagnostics'])
        levels = [(ord(st.level) if isinstance(st.level, bytes) else st.level, st.message)
                  for _, m in h.got['diagnostics'] for st in m.status]
        assert levels and all(level < 2 for level, _ in levels), levels
        h.spin(1.0, odom=POSE, until=lambda: h.got['markers'])
        assert h.got['markers']
        assert h.diagnostics()[2]['lifecycle'] == 'active'

        # deactivate: nothing later than 50 ms after the transition's answer
        assert transition(h, Transition.TRANSITION_DEACTIVATE)
        answered = time.monotonic()
        h.spin(2.5 * PERIOD_S, odom=POSE)
        assert setpoints_after(h, answered + 0.05) == []
        assert state(h) == 'inactive'

        # deactivate -> activate resumes at once, with the current inputs
        h.clear()
        sent = time.monotonic()
        assert transition(h, Transition.TRANSITION_ACTIVATE)
        h.spin(2.0 * PERIOD_S, odom=POSE, until=lambda: h.got['course'])
        assert h.got['course'] and h.got['course'][0][0] - sent < PERIOD_S
        assert h.got['course'][0][1].data == pytest.approx(expected, abs=1e-6)

        # cleanup forgets obstacles and goal; configured again it waits for a new goal
        assert transition(h, Transition.TRANSITION_DEACTIVATE)
        assert transition(h, Transition.TRANSITION_CLEANUP)
        assert state(h) == 'unconfigured'
        assert transition(h, Transition.TRANSITION_CONFIGURE)
        assert transition(h, Transition.TRANSITION_ACTIVATE)
        h.clear()
        h.spin(1.5, odom=POSE)
        assert h.got['course'] == []
        level, message, values = h.diagnostics()
        assert values['state'] == 'no_goal' and values['obstacles tracked'] == '0', values
        h.pub_goal.publish(goal_msg(h.now_s(), 300.0, 0.0))
        course = h.settle(POSE)[0]
        assert course is not None and course.data == pytest.approx(math.atan2(-3.0, 300.0))

        # an invalid transition is refused by the state machine; the node carries on
        assert not transition(h, Transition.TRANSITION_CONFIGURE)
        assert state(h) == 'active'
        assert transition(h, Transition.TRANSITION_ACTIVE_SHUTDOWN)
        h.proc.wait(timeout=10.0)                 # finalized: the process ends by itself
        assert h.proc.returncode == 0, h.output()
    finally:
        h.close()


@pytest.mark.integration
def test_a_failing_transition_is_reported_and_the_node_stays_usable(monkeypatch, capfd):
    from deepc_avoidance.ros import guidance_node as G

    context = Context()
    rclpy.init(context=context, domain_id=claim_domain())
    node = G.GuidanceNode(context=context,
                          parameter_overrides=[Parameter('autostart', value=False)])
    try:
        def label():
            return node._state_machine.current_state[1]

        def broken(*args, **kwargs):
            raise RuntimeError('no memory for the session')

        with monkeypatch.context() as m:
            m.setattr(G, 'GuidanceSession', broken)
            assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert label() == 'unconfigured'
        assert 'configure failed: no memory for the session' in capfd.readouterr().err
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert label() == 'inactive'
        with monkeypatch.context() as m:
            m.setattr(node.session.core, 'reset', broken)
            assert node.trigger_activate() == TransitionCallbackReturn.FAILURE
        assert label() == 'inactive' and not node._active
        assert 'activate failed: no memory for the session' in capfd.readouterr().err
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert label() == 'active'
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert label() == 'unconfigured' and node.session is None
        assert State.PRIMARY_STATE_UNCONFIGURED == node._state_machine.current_state[0]
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)

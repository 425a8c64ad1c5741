"""nodes/node_hooks.py: schema declaration, checked run-time changes, log levels (tier 2).

Nodes on a private rclpy context; nothing is spun, set_parameters runs the callbacks inline.
"""

import pytest
import rclpy
from rclpy.parameter import Parameter

from slungload_ros.core.errors import ParameterError
from slungload_ros.io.live_params import LiveParams
from slungload_ros.nodes.node_hooks import declare_static, level_log, watch_parameters
from slungload_ros.nodes.params import static_keys

#: The ``ros`` fixture (conftest.py) runs this module's context in a domain of its own.
ENV = {'ROS_DOMAIN_ID': '133'}


def _ordered_rates(p):
    # mocap_bridge's cross-key rule (links/mocap_health.py), written out so this test
    # checks the hook, not the bridge.
    if p['diagnostics.rate_error_ratio'] > p['diagnostics.rate_warn_ratio']:
        raise ParameterError('diagnostics.rate_error_ratio: must be <= '
                             'diagnostics.rate_warn_ratio')


@pytest.fixture
def context(ros):
    return ros


@pytest.fixture
def node(ros):
    n = rclpy.create_node('mocap_bridge', context=ros,
                          automatically_declare_parameters_from_overrides=True)
    yield n
    n.destroy_node()


def test_start_up_keys_are_refused_and_cross_checked_keys_guarded(node):
    values = declare_static(node, 'mocap_bridge')
    live = LiveParams(values, _ordered_rates)
    watch_parameters(node, live)
    # Start-up keys are read-only (rclpy refuses them) or refused with a reason.
    assert node.describe_parameter('mocap.source').read_only or \
        'mocap.source' in static_keys('mocap_bridge')
    res = node.set_parameters([Parameter('mocap.source', value='relay')])[0]
    assert not res.successful
    warn = values['diagnostics.rate_warn_ratio']
    res = node.set_parameters([Parameter('diagnostics.rate_error_ratio',
                                         value=min(warn + 0.05, 1.0))])[0]
    assert not res.successful
    assert res.reason == 'diagnostics.rate_error_ratio: must be <= diagnostics.rate_warn_ratio'
    assert live.values['diagnostics.rate_error_ratio'] == values['diagnostics.rate_error_ratio']
    res = node.set_parameters([Parameter('diagnostics.rate_error_ratio', value=warn)])[0]
    assert res.successful and live.values['diagnostics.rate_error_ratio'] == warn


def test_declare_static_refuses_start_up_keys_with_a_reason(context):
    n = rclpy.create_node('drone_bridge', context=context,
                          automatically_declare_parameters_from_overrides=True)
    try:
        declare_static(n, 'drone_bridge')
        assert 'diagnostics.period_s' in static_keys('drone_bridge')
        res = n.set_parameters([Parameter('diagnostics.period_s', value=2.0)])[0]
        assert not res.successful and 'restart drone_bridge' in res.reason
    finally:
        n.destroy_node()


def test_declare_static_checks_values(context):
    n = rclpy.create_node('mocap_bridge', context=context,
                          automatically_declare_parameters_from_overrides=True,
                          parameter_overrides=[Parameter('mocap.no_such_key', value=1)])
    try:
        with pytest.raises(ParameterError, match='no_such_key'):
            declare_static(n, 'mocap_bridge')
    finally:
        n.destroy_node()


class FakeLogger:
    def __init__(self, calls):
        self.calls = calls

    def info(self, text, **kw):
        self.calls.append(('info', text, kw))

    def warning(self, text, **kw):
        self.calls.append(('warning', text, kw))

    def error(self, text, **kw):
        self.calls.append(('error', text, kw))


def test_level_log_routes_levels_and_looks_the_logger_up_each_time(node, monkeypatch):
    log = level_log(node, 2.5)
    calls = []
    monkeypatch.setattr(node, 'get_logger', lambda: FakeLogger(calls))
    for level in ('info', 'warning', 'warning_throttled', 'error', 'error_throttled', 'fatal'):
        log(level, level)
    assert calls == [('info', 'info', {}), ('warning', 'warning', {}),
                     ('warning', 'warning_throttled', {'throttle_duration_sec': 2.5}),
                     ('error', 'error', {}),
                     ('error', 'error_throttled', {'throttle_duration_sec': 2.5}),
                     ('error', 'fatal', {})]


def test_level_log_on_the_real_logger_throttles_per_level(node):
    log = level_log(node, 60.0)
    # rclpy refuses a call site whose severity changes between calls; every level has its
    # own, so mixing them raises nothing, and a throttled line repeated is dropped.
    for _ in range(3):
        for level in ('info', 'warning_throttled', 'error_throttled', 'warning', 'error'):
            log(level, f'test line {level}')

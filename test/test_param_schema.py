"""The one parameter schema: files, nodes and the offline tools resolve the same values."""

import glob
import os

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.params import ControllerParams, VehicleParams
from slungload_ros.params import file_problems, load_schema, resolve

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'config')
FILES = sorted(glob.glob(os.path.join(CONFIG, '*.yaml')))
CONTROLLER_FILES = [os.path.join(CONFIG, f) for f in
                    ('vehicle.yaml', 'controller.yaml', 'mission.yaml')]
ENV = {'ROS_DOMAIN_ID': '57', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def _write(tmp_path, text, name='p.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_every_key_of_the_config_files_is_declared_with_a_valid_value():
    for path in FILES:
        assert file_problems(path) == [], path


def test_every_default_has_its_type_and_lies_in_its_range():
    schema = load_schema()
    for key, d in schema.defs.items():
        assert d.check(d.default) == d.default, key
        assert d.description, key
    for spec in schema.nodes.values():
        for key, value in spec.defaults.items():
            assert schema.defs[key].check(value) == value


def test_schema_defaults_equal_the_config_files():
    for node in load_schema().nodes:
        assert resolve(node, []) == resolve(node, FILES) or node == 'evaluate', node


def test_an_undeclared_key_in_a_node_section_names_file_key_and_nearest(tmp_path):
    path = _write(tmp_path, 'controller:\n  ros__parameters:\n    controller:\n'
                  '      horizn: 30\n')
    with pytest.raises(ParameterError) as err:
        resolve('controller', [path])
    msg = str(err.value)
    assert path in msg and 'controller.horizn' in msg and 'controller.horizon' in msg
    assert file_problems(path) and 'controller.horizon' in file_problems(path)[0]


def test_a_known_key_the_node_does_not_read_is_an_error_in_its_section(tmp_path):
    # The trap of issue 14: the mission reads this key, the controller never did.
    path = _write(tmp_path, 'controller:\n  ros__parameters:\n    freshness:\n'
                  '      mocap_timeout_s: 0.2\n')
    with pytest.raises(ParameterError, match='freshness.mocap_timeout_s'):
        resolve('controller', [path])
    # In /** it is a shared key: the mission takes it, the controller leaves it.
    shared = _write(tmp_path, '/**:\n  ros__parameters:\n    freshness:\n'
                    '      mocap_timeout_s: 0.2\n', 'shared.yaml')
    assert resolve('mission', [shared])['freshness.mocap_timeout_s'] == 0.2
    assert 'freshness.mocap_timeout_s' not in resolve('controller', [shared])


def test_set_overrides_are_checked_and_ints_widen_to_doubles():
    with pytest.raises(ParameterError, match=r'--set: controller.horizn.*controller.horizon'):
        resolve('evaluate', FILES, {'controller.horizn': 3}, origin='--set')
    p = resolve('evaluate', FILES, {'estimator.p0': 2}, origin='--set')
    assert p['estimator.p0'] == 2.0 and isinstance(p['estimator.p0'], float)
    with pytest.raises(ParameterError, match='controller.type'):
        resolve('evaluate', FILES, {'controller.type': 'pid'})


def test_params_check_cli_exits_non_zero_with_the_message(tmp_path, capsys):
    from slungload_ros.tools.cli import main
    bad = _write(tmp_path, '/**:\n  ros__parameters:\n    bounds:\n      thrust_mx_n: 9.0\n')
    assert main(['params', 'check', bad]) == 1
    err = capsys.readouterr().err
    assert 'bounds.thrust_mx_n' in err and 'bounds.thrust_max_n' in err and bad in err
    assert main(['params', 'check'] + FILES) == 0


def test_msg_docs_parameter_tables_are_current():
    from slungload_ros.params.docs import stale_blocks
    assert stale_blocks() == [], 'run: slungload params docs --write'


def test_core_dataclass_defaults_are_the_schema_defaults():
    v = VehicleParams()
    assert v.m_q == load_schema().default('vehicle.mass_quad_kg')
    assert ControllerParams().horizon == load_schema().default('controller.horizon')


def test_controller_node_and_evaluate_resolve_identical_controller_parameters(ros, tmp_path):
    from slungload_ros.nodes.controller_node import ControllerNode
    # A user's file that changes the formulation for everyone and the horizon for the
    # controller: both readers must see both.
    user = _write(tmp_path, '/**:\n  ros__parameters:\n    controller:\n      type: lqi\n'
                  'controller:\n  ros__parameters:\n    controller:\n      horizon: 12\n'
                  '    solver:\n      max_iter: 150\n')
    files = CONTROLLER_FILES + [user]
    args = ['--ros-args'] + [a for f in files for a in ('--params-file', f)]
    node = ControllerNode(context=ros, cli_args=args)
    try:
        offline = resolve('evaluate', files)
        cp_node, cp_eval = node.cp, ControllerParams.from_params(offline)
        assert cp_node.kind == cp_eval.kind == 'lqi' and cp_node.horizon == 12
        for f in ('kind', 'feedback', 'horizon', 'ts', 'discretisation', 'du_constraint',
                  'slack_weight', 'solver'):
            assert getattr(cp_node, f) == getattr(cp_eval, f), f
        for f in ('Q', 'R', 'Qi', 'Qu', 'du_max'):
            np.testing.assert_array_equal(getattr(cp_node, f), getattr(cp_eval, f))
        for key in node.params:
            if key in offline and not key.startswith('scheduling.'):
                assert node.params[key] == offline[key], key
    finally:
        node.destroy_node()


def test_a_node_refuses_an_undeclared_key_of_its_file(ros, tmp_path):
    from slungload_ros.nodes.controller_node import ControllerNode
    bad = _write(tmp_path, 'controller:\n  ros__parameters:\n    hover_law:\n      kp_zz: 1.0\n')
    args = ['--ros-args'] + [a for f in CONTROLLER_FILES + [bad]
                             for a in ('--params-file', f)]
    with pytest.raises(ParameterError) as err:
        ControllerNode(context=ros, cli_args=args)
    msg = str(err.value)
    assert bad in msg and 'hover_law.kp_zz' in msg and 'hover_law.kp_z' in msg


def test_a_node_takes_an_integer_for_a_double_and_describes_the_key(ros, tmp_path):
    from slungload_ros.nodes.controller_node import ControllerNode
    user = _write(tmp_path, 'controller:\n  ros__parameters:\n    hover_law:\n      kp_z: 4\n')
    args = ['--ros-args'] + [a for f in CONTROLLER_FILES + [user]
                             for a in ('--params-file', f)]
    node = ControllerNode(context=ros, cli_args=args)
    try:
        assert node.get_parameter('hover_law.kp_z').value == 4.0
        desc = node.describe_parameter('hover_law.kp_z')
        assert '[N/m]' in desc.description and desc.floating_point_range
        desc = node.describe_parameter('controller.type')
        assert 'mpc_du' in desc.additional_constraints
        from rclpy.parameter import Parameter
        res = node.set_parameters([Parameter('controller.horizon', value=5)])[0]
        assert not res.successful and 'restart' in res.reason
    finally:
        node.destroy_node()


def _differences(before, after, path=''):
    """Paths where ``after`` differs from ``before`` by more than 1e-9 (relative above 1)."""
    if isinstance(before, dict):
        assert set(before) == set(after), path
        return [d for k in before for d in _differences(before[k], after[k], f'{path}.{k}')]
    if isinstance(before, list):
        assert len(before) == len(after), path
        return [d for i, (b, a) in enumerate(zip(before, after))
                for d in _differences(b, a, f'{path}[{i}]')]
    if isinstance(before, float) and isinstance(after, (int, float)):
        return [] if abs(before - after) <= 1e-9 * max(1.0, abs(before)) else [path]
    return [] if before == after else [path]


def test_table_rows_equal_the_recorded_ones(capsys):
    """``slungload table --json`` against test/data/table_reference.json: first a run of commit
    4ef2a94 (before the schema), recorded again when the closed loop changed on purpose
    (the offline filter starting from the first measurements, not from zero; MPC-du's own
    state weight with 100 on the swing rates, chosen over the robust set: issue 15)."""
    import json
    from slungload_ros.tools.cli import main
    with open(os.path.join(REPO, 'test', 'data', 'table_reference.json')) as fh:
        before = json.load(fh)
    assert main(['table', '--json']) == 0
    after = json.loads(capsys.readouterr().out)
    # CPU time of the solves is the only thing allowed to differ.
    assert [d for d in _differences(before, after) if 'solve' not in d] == []


def test_graph_parameter_files_go_through_the_same_check(tmp_path):
    import yaml
    from slungload_ros.tools.graph import node_parameters, write_node_params
    with pytest.raises(ParameterError, match='controller.horizon'):
        node_parameters('controller', FILES, {'controller.horizn': 3})
    # --set is shared by the nodes: each takes the keys it declares.
    assert node_parameters('mission', FILES, {'controller.horizon': 3})['plan.dwell_s']
    path = write_node_params('controller', FILES, str(tmp_path / 'c.yaml'),
                             {'controller.horizon': 3})
    flat = yaml.safe_load(open(path))['/**']['ros__parameters']
    assert flat['controller.horizon'] == 3 and 'plan.dwell_s' not in flat


def test_the_chain_file_gives_each_node_of_the_process_its_own_section(ros, tmp_path):
    """``chain.yaml`` (one ``/**/<node>`` section per node of the composed chain) read by rcl
    itself: each node takes its own keys, in a namespace, as from its own file."""
    from slungload_ros.nodes.controller_node import ControllerNode
    from slungload_ros.nodes.estimator_node import EstimatorNode
    from slungload_ros.tools.graph import graph_nodes, node_parameters, write_node_params
    assert graph_nodes(compose=True) == ['sim', 'chain', 'mission']
    path = write_node_params('chain', FILES, str(tmp_path / 'chain.yaml'),
                             {'controller.horizon': 31, 'estimator_node.phase_lock_ratio': 0.6})
    args = ['--ros-args', '--params-file', path]
    ctl = ControllerNode(context=ros, namespace='/chainfile', cli_args=args)
    est = EstimatorNode(context=ros, namespace='/chainfile', cli_args=args)
    try:
        assert ctl.params['controller.horizon'] == 31
        assert est.params['estimator_node.phase_lock_ratio'] == 0.6
        for node, name in ((ctl, 'controller'), (est, 'estimator')):
            assert node.params == node_parameters(name, FILES, {
                'controller.horizon': 31, 'estimator_node.phase_lock_ratio': 0.6})
        assert not ctl.has_parameter('estimator_node.phase_lock_ratio')
    finally:
        est.destroy_node()
        ctl.destroy_node()


def test_params_docs_checks_the_installed_tables_outside_a_checkout(tmp_path):
    """An install (no source tree beside the package) checks share/slungload_ros/msg_docs."""
    import shutil
    import subprocess
    exe = shutil.which('slungload')
    if exe is None:
        pytest.skip('no installed slungload console script on PATH')
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    proc = subprocess.run([exe, 'params', 'docs'], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]

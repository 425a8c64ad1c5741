"""Shared fixtures. Tests import the package from this checkout, installed or not."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

CONFIG = os.path.join(ROOT, 'config')
SHARED_REFERENCE = os.path.join(os.path.dirname(ROOT), 'shared', 'reference')


@pytest.fixture(scope='session')
def config_files():
    names = ('vehicle.yaml', 'estimator.yaml', 'controller.yaml', 'evaluate.yaml')
    return [os.path.join(CONFIG, n) for n in names]


@pytest.fixture(scope='session')
def params(config_files):
    from slungload_ros.core.params import load_param_files
    return load_param_files(config_files)


@pytest.fixture(scope='session')
def vehicle(params):
    from slungload_ros.core.params import VehicleParams
    return VehicleParams.from_params(params)


@pytest.fixture(scope='module')
def ros(request):
    """An rclpy context of the requesting module only, isolated from other processes' graphs.

    The module's ``ENV`` dict (``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE``) is set
    while the context lives, so each module talks in a domain of its own.
    """
    env = getattr(request.module, 'ENV')
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v

"""Tier 3: a load the configuration does not describe, flown through the real node graph.

The files say the thesis's load (0.045 kg on 1.12 m); the simulator carries another one, and
its quadrotor is 30 % heavier than configured. `slungload fly --sim` must take off, identify
the load (estimator/load, reported in the summary's ``load``) and deliver it as well as the
thesis's load. Selected with ``-m graph``. The domain is ``ROS_DOMAIN_ID`` when set (a shared
machine), else 76.
"""

import json
import os
import subprocess
import sys

import pytest

from slungload_ros.tools.graph import free_port_offset

pytestmark = pytest.mark.graph

DOMAIN_ID = int(os.environ.get('ROS_DOMAIN_ID', '76'))
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.parametrize('mass, cable', [(0.15, 0.8), (0.02, 1.3)])
def test_an_unknown_load_is_identified_and_delivered(tmp_path, mass, cable):
    offset = free_port_offset(150 + os.getpid() % 50)
    cmd = [sys.executable, '-m', 'slungload_ros.tools.cli', 'fly', '--sim', '--json',
           '--port-offset', str(offset), '--domain-id', str(DOMAIN_ID),
           '--log-dir', str(tmp_path / 'logs'),
           '--sim-set', f'vehicle.mass_load_kg={mass}',
           '--sim-set', f'vehicle.cable_length_m={cable}',
           '--sim-set', 'sim.mass_mismatch=0.3']
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300.0, env=env,
                          cwd=ROOT)
    assert proc.stdout, proc.stderr[-3000:]
    s = json.loads(proc.stdout)
    load = s['load']
    assert load is not None and load['status'] == 'converged', (load, proc.stderr[-2000:])
    assert abs(load['cable_length_m'] - cable) < 0.02
    assert abs(load['load_mass_kg'] - mass) < 0.15 * mass
    assert proc.returncode == 0 and s['success'] is True, proc.stderr[-3000:]
    assert s['delivery_error_m'] < 0.02
    # The swing bias learned in Hover (core/swing_bias.py) and MPC-du's swing-rate weight
    # bring both loads to about 3.4-3.7 deg in transport and 0.07-0.15 deg after arrival.
    assert s['max_swing_transport_deg'] is not None and s['max_swing_transport_deg'] <= 5.0
    assert s['residual_swing_deg'] is not None and s['residual_swing_deg'] < 1.0, \
        (s['residual_swing_deg'], s['arrival_s'])

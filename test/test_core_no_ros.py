"""core/, links/ and sim/ import without rclpy (the layering rule of the architecture)."""

import os
import subprocess
import sys

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), '..'))

SCRIPT = r'''
import importlib, pkgutil, sys
import slungload_ros
names = []
for pkg in ('slungload_ros.core', 'slungload_ros.links', 'slungload_ros.sim'):
    mod = importlib.import_module(pkg)
    names.append(pkg)
    for info in pkgutil.walk_packages(mod.__path__, pkg + '.'):
        importlib.import_module(info.name)
        names.append(info.name)
bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))
print(len(names), ' '.join(names))
print('RCLPY', bad)
'''


def test_core_links_sim_do_not_import_rclpy():
    env = dict(os.environ, PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, '-c', SCRIPT], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    count, names = out.stdout.splitlines()[0].split(' ', 1)
    for must in ('slungload_ros.core.mission', 'slungload_ros.core.flight_laws',
                 'slungload_ros.core.flight_plan', 'slungload_ros.core.estimator',
                 'slungload_ros.links', 'slungload_ros.sim'):
        assert must in names.split()
    assert int(count) >= 20
    assert out.stdout.splitlines()[1] == 'RCLPY []', out.stdout

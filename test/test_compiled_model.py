"""The compiled plant steps (sim/compiled_model.py) against core/model.py, the reference."""

import dataclasses

import numpy as np
import pytest

from slungload_ros.core.errors import ParameterError
from slungload_ros.core.model import Disturbance, SlungLoadModel, hover_state
from slungload_ros.sim.compiled_model import CompiledModel
from slungload_ros.sim.offline import run_closed_loop, step_scenario
from slungload_ros.sim.robust import Mismatch

#: A pivot offset's 3 x 3 products are summed in another order than numpy's (module
#: docstring); everything else is the same arithmetic.
ROUND_OFF = 1e-12


def _disturbed(pivot):
    return Disturbance(force_quad=np.array([0.3, -0.2, 0.5]),
                       force_load=np.array([-0.05, 0.04, 0.1]),
                       input_offset=np.array([0.2, 0.01, -0.02]),
                       attitude_bias=np.array([0.01, -0.015]),
                       pivot_offset=np.array(pivot, dtype=float))


def _states(rng, n):
    xs = []
    for _ in range(n):
        x = hover_state(rng.uniform(-2.0, 2.0, 3), rng.uniform(-1.2, 1.2),
                        rng.uniform(-1.2, 1.2))
        x[5:10] = rng.uniform(-2.0, 2.0, 5)
        x[10:14] = rng.uniform(-0.3, 0.3, 4)
        xs.append(x)
    return xs


@pytest.mark.parametrize('pivot', [(0.0, 0.0, 0.0), (0.02, -0.01, -0.05)])
def test_derivatives_agree_with_the_reference(vehicle, pivot):
    model = SlungLoadModel(vehicle.with_masses(m_q=vehicle.m_q * 1.1), _disturbed(pivot))
    fast = CompiledModel(model)
    rng = np.random.default_rng(7)
    for x in _states(rng, 200):
        u = vehicle.u_eq + rng.normal(0.0, [1.0, 0.1, 0.1])
        ref = model.derivatives(x, u)
        got = fast.derivatives(x, u)
        if not any(pivot):
            np.testing.assert_array_equal(got, ref)
        else:
            np.testing.assert_allclose(got, ref, rtol=ROUND_OFF, atol=ROUND_OFF)


@pytest.mark.parametrize('pivot', [(0.0, 0.0, 0.0), (0.02, -0.01, -0.05)])
def test_steps_agree_with_the_reference_over_a_flight_of_inputs(vehicle, pivot):
    model = SlungLoadModel(vehicle, _disturbed(pivot))
    fast = CompiledModel(model)
    rng = np.random.default_rng(11)
    us = vehicle.u_eq + rng.normal(0.0, [0.5, 0.05, 0.05], (2000, 3))
    offs = rng.normal(0.0, [0.1, 0.01, 0.01], (2000, 3))
    x = hover_state([0.0, 0.0, 1.0], 0.3, -0.3)
    xs = fast.steps(x, us, 1e-3, offs)
    ref = np.empty_like(xs)
    for i in range(us.shape[0]):
        model.d.input_offset = offs[i]
        x = ref[i] = model.step(x, us[i], 1e-3)
    assert not np.array_equal(xs[0], xs[-1])
    if not any(pivot):
        np.testing.assert_array_equal(xs, ref)
    else:
        np.testing.assert_allclose(xs, ref, rtol=0.0, atol=1e-9)
    # One step, with the disturbance's own input offset.
    np.testing.assert_allclose(fast.step(x, us[0], 1e-3), model.step(x, us[0], 1e-3),
                               rtol=0.0, atol=1e-12)


def test_changed_forces_are_read_at_every_call(vehicle):
    d = Disturbance()
    model = SlungLoadModel(vehicle, d)
    fast = CompiledModel(model)
    x = hover_state([0.0, 0.0, 1.0])
    before = fast.step(x, vehicle.u_eq, 1e-3)
    d.force_quad = np.array([1.0, 0.0, 0.0])
    after = fast.step(x, vehicle.u_eq, 1e-3)
    np.testing.assert_array_equal(after, model.step(x, vehicle.u_eq, 1e-3))
    assert after[5] > before[5]


@pytest.mark.parametrize('kind,mismatch', [
    ('mpc_du', None),
    ('lqi', Mismatch('pivot', pivot_offset_m=(0.02, 0.0, -0.05), command_delay_s=0.02,
                     mocap_latency_s=0.02))])
def test_closed_loop_flight_is_the_same_with_either_plant(params, vehicle, kind, mismatch):
    q = dict(params)
    q['evaluate.step.duration_s'] = 4.0
    traces = {}
    for kernel in ('python', 'compiled'):
        q['evaluate.plant_kernel'] = kernel
        traces[kernel] = run_closed_loop(q, step_scenario(q, vehicle), kind, mismatch=mismatch)
    a, b = traces['python'], traces['compiled']
    assert a.t.shape == (400,)
    # The flight moves (a step of 1 m in x and y), so the comparison is not of two hovers.
    assert np.ptp(a.x[:, 0]) > 0.3
    for field in ('x', 'load', 'attitude', 'u', 'xi_hat'):
        np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=0.0, atol=1e-6,
                                   err_msg=field)


def test_unknown_plant_kernel_is_refused(params, vehicle):
    q = dict(params)
    q['evaluate.plant_kernel'] = 'cython'
    with pytest.raises(ParameterError, match='plant_kernel'):
        run_closed_loop(q, step_scenario(q, vehicle), 'lqi')


def test_a_model_of_other_parameters_is_not_mixed_up(vehicle):
    # The constants are copied per instance: two models side by side keep their own.
    long_cable = dataclasses.replace(vehicle, l=vehicle.l * 1.5)
    a = CompiledModel(SlungLoadModel(vehicle))
    b = CompiledModel(SlungLoadModel(long_cable))
    x = hover_state([0.0, 0.0, 1.0], 0.2, 0.1)
    np.testing.assert_array_equal(b.step(x, vehicle.u_eq, 1e-3),
                                  SlungLoadModel(long_cable).step(x, vehicle.u_eq, 1e-3))
    np.testing.assert_array_equal(a.step(x, vehicle.u_eq, 1e-3),
                                  SlungLoadModel(vehicle).step(x, vehicle.u_eq, 1e-3))

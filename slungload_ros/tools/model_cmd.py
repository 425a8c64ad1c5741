"""`slungload model`: the linearised model of Sec. 2-4."""

import numpy as np

from ..core.linear import discretise, linearise
from ..core.model import N_INPUTS, N_OUTPUTS, N_STATES
from ..core.params import VehicleParams
from .common import add_config_args, emit_json, load_config

__all__ = ['register']


def register(sub) -> None:
    p = sub.add_parser('model', help='eigenvalues of the linearised hover model')
    add_config_args(p)
    p.add_argument('--ts', type=float, default=None, help='also show discrete eigenvalues')
    p.add_argument('--json', action='store_true', help='machine-readable output')
    p.set_defaults(func=run)


def run(args) -> int:
    vehicle = VehicleParams.from_params(load_config(args))
    lm = linearise(vehicle)
    eig = sorted(lm.eigenvalues, key=lambda z: (round(z.real, 6), round(z.imag, 6)))
    out = {'eigenvalues': [[float(z.real), float(z.imag)] for z in eig],
           'n_states': N_STATES, 'n_inputs': N_INPUTS, 'n_outputs': N_OUTPUTS}
    if args.ts:
        for method in ('zoh', 'euler'):
            d = discretise(lm, args.ts, method)
            out[f'discrete_{method}_max_modulus'] = float(np.max(np.abs(d.eigenvalues)))
    if args.json:
        emit_json(out)
        return 0
    print(f'Linearised at hover: {N_STATES} states, {N_INPUTS} inputs, {N_OUTPUTS} outputs')
    print(f'pendulum pair sqrt(g (mQ+mL)/(mQ l)) = {vehicle.pendulum_frequency:.4f} rad/s')
    for re, im in out['eigenvalues']:
        print(f'  {re:+.4f} {im:+.4f}j')
    for key in ('discrete_zoh_max_modulus', 'discrete_euler_max_modulus'):
        if key in out:
            print(f'{key}: {out[key]:.6f}')
    return 0

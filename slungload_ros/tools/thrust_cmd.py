"""`slungload thrust-map`: refit Eq. 4-1 from the scale measurements of Appendix B."""

import os

import numpy as np

from ..core.thrust_map import THESIS_COEFFICIENTS, fit_thrust_table
from .common import emit_json

__all__ = ['register', 'default_table']


def default_table() -> str:
    """The copy of thrust_table_B1.csv shipped in the package."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        'data', 'thrust_table_B1.csv')


def register(sub) -> None:
    p = sub.add_parser('thrust-map', help='refit the Newton-to-autopilot thrust map (Eq. 4-1)')
    p.add_argument('--csv', default=None, help='table with thrust_level_pprz, scale_weight_g '
                   '(default: the packaged thrust_table_B1.csv)')
    p.add_argument('--degree', type=int, default=2)
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=run)


def run(args) -> int:
    path = args.csv or default_table()
    coeffs, rms, n = fit_thrust_table(path, args.degree)
    import csv
    with open(path, newline='') as fh:
        rows = list(csv.DictReader(fh))
    f = np.array([float(r['scale_weight_g']) * 9.81e-3 for r in rows])
    y = np.array([float(r['thrust_level_pprz']) for r in rows])
    rms_thesis = float(np.sqrt(np.mean((np.polyval(THESIS_COEFFICIENTS, f) - y) ** 2)))
    out = {'csv': path, 'rows': n, 'degree': args.degree,
           'coefficients': [float(c) for c in coeffs], 'rms_residual_units': rms,
           'thesis_coefficients': list(THESIS_COEFFICIENTS),
           'thesis_rms_residual_units': rms_thesis}
    if args.json:
        emit_json(out)
        return 0
    terms = ' '.join(f'{c:+.4g} f^{args.degree - i}' for i, c in enumerate(coeffs))
    print(f'fit on {n} rows of {path}:')
    print(f'  f_pprz = {terms}   (rms residual {rms:.1f} units)')
    print(f'  thesis Eq. 4-1: -71.2 f^2 + 1751 f - 497.5   (rms residual {rms_thesis:.1f} units)')
    print('Put the coefficients in config/vehicle.yaml thrust_map.coefficients to use them.')
    return 0

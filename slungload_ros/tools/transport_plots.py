"""Figures of the transport scenario (``slungload evaluate --scenario transport --plot``)."""

import numpy as np

from ..core.metrics import cable_angle
from ..sim.transport import TransportRun, planned_vs_flown
from .plots import FigureSaver, _label_time_plot, _mpl

__all__ = ['plot_transport']


def plot_transport(run: TransportRun, outdir: str, title: str) -> list:
    """Write the planned against the flown path, and the swing, as PNGs; return their paths.

    Without a plan (mpc_du, lqi ...) the set point the controller was given stands in for
    the planned position and no planned swing is drawn.

    Args:
        run: A :func:`~slungload_ros.sim.transport.run_transport` result.
        outdir: Output folder (created).
        title: Figure title prefix.
    """
    plt = _mpl()
    save = FigureSaver(plt, outdir, 110)
    tr = run.trace
    t = tr.t
    if run.plan is not None:
        _, pos, sw_plan = planned_vs_flown(run)
        label = 'planned'
    else:
        pos, sw_plan, label = tr.ref, None, 'set point'
    swing = np.degrees(cable_angle(tr.x[:, 3], tr.x[:, 4]))
    # The time plots show the move: from a second before it to 8 s after it starts.
    t_move = run.scenario.info['t_move']
    window = (max(float(t[0]), t_move - 1.0), min(float(t[-1]), t_move + 8.0))

    fig, axes = plt.subplots(2, 1, figsize=(8, 6))
    ax = axes[0]
    ax.plot(pos[:, 0], pos[:, 1], '--', label=label)
    ax.plot(tr.x[:, 0], tr.x[:, 1], label='flown (quadrotor)')
    ax.plot(tr.load[:, 0], tr.load[:, 1], alpha=0.6, label='load')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_title(f'{title}: path')
    ax.legend()
    ax.grid(alpha=0.3)
    ax = axes[1]
    dist = np.linalg.norm(tr.x[:, 0:3] - tr.x[0, 0:3], axis=1)
    ax.plot(t, np.linalg.norm(pos - tr.x[0, 0:3], axis=1), '--', label=label)
    ax.plot(t, dist, label='flown')
    ax.set_xlim(*window)
    _label_time_plot(ax, 'distance from start [m]', f'{title}: progress')
    save(fig, 'transport_path.png')

    fig, ax = plt.subplots(1, 1, figsize=(8, 3.5))
    if sw_plan is not None:
        ax.plot(t, np.degrees(sw_plan), '--', label='planned')
    ax.plot(t, swing, label='flown')
    ax.axhline(run.summary.get('swing_limit_deg') or 10.0, color='k', lw=0.8, ls=':',
               label='swing limit')
    ax.set_xlim(*window)
    _label_time_plot(ax, 'cable angle [deg]', f'{title}: swing')
    save(fig, 'transport_swing.png')
    return save.paths

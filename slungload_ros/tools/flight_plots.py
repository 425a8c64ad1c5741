"""Figures of a recorded flight (``slungload plot``): position, swing, attitude, thrust, solver.

The data come from :func:`~slungload_ros.tools.flight_report.flight_from_messages`; the
mission states shade every figure. matplotlib is imported when a figure is drawn, so the
report's numbers need no plotting stack.
"""

import math
from typing import Dict, List

import numpy as np

from .flight_report import FlightData, Series
from .plots import FigureSaver, _mpl

__all__ = ['STATE_COLOURS', 'plot_flight']

#: Shading of the mission states on every time plot.
STATE_COLOURS = {'Off': '#bbbbbb', 'Idle': '#9ecae1', 'Hover': '#fdd49e', 'Auto': '#a1d99b',
                 'Manual': '#fcbba1'}


def _bands(ax, data: FlightData) -> None:
    """Shade the mission states (labelled once each, for :func:`_legends`)."""
    seen = set()
    for state, a, b in data.states:
        ax.axvspan(a, b, color=STATE_COLOURS.get(state, '#eeeeee'), alpha=0.35, lw=0,
                   label=None if state in seen else state)
        seen.add(state)


def _legends(ax, states: bool, loc: str = 'lower right') -> None:
    """One legend for the signals and, if ``states``, one for the state bands."""
    from matplotlib.lines import Line2D
    handles, labels = ax.get_legend_handles_labels()
    lines = [(h, lab) for h, lab in zip(handles, labels) if isinstance(h, Line2D)]
    bands = [(h, lab) for h, lab in zip(handles, labels) if not isinstance(h, Line2D)]
    if states and bands:
        ax.add_artist(ax.legend(*zip(*bands), loc='upper right', fontsize=7,
                                ncol=len(bands), title='mission state', title_fontsize=7))
    if lines:
        ax.legend(*zip(*lines), loc=loc, fontsize=7)


def _finish(ax, ylabel):
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _finish_time_plot(save, fig, ax, ylabel: str, title: str, name: str,
                      loc: str = 'lower right') -> None:
    """Label a one-axes time plot, add its legends (with the state bands) and write it."""
    _finish(ax, ylabel)
    ax.set_xlabel('time [s]')
    ax.set_title(title)
    _legends(ax, states=True, loc=loc)
    save(fig, name)


def _finish_time_stack(save, fig, axes, ylabels, title: str, name: str) -> None:
    """Label a stack of time plots (the state bands' legend on the top one) and write it."""
    for i, (ax, ylabel) in enumerate(zip(axes, ylabels)):
        _finish(ax, ylabel)
        _legends(ax, states=(i == 0))
    axes[0].set_title(title)
    axes[-1].set_xlabel('time [s]')
    save(fig, name)


def _step(ax, series: Series, col: int, t_end: float, **kw):
    if not len(series):
        return
    t = np.append(series.t, t_end)
    v = np.append(series.v[:, col], series.v[-1, col])
    ax.step(t, v, where='post', **kw)


def plot_flight(data: FlightData, outdir: str, bounds: Dict[str, float],
                title: str = 'flight') -> List[str]:
    """Write position, swing, attitude, thrust, solver (and xy, latency) PNGs.

    Args:
        data: The flight.
        outdir: Folder (created).
        bounds: 'thrust_min_n', 'thrust_max_n', 'angle_max_rad' (vehicle.yaml).
        title: Figure title prefix.

    Returns:
        Paths of the PNGs written.
    """
    plt = _mpl()
    save = FigureSaver(plt, outdir, 100)

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, (ax, lab) in enumerate(zip(axes, 'xyz')):
        _bands(ax, data)
        if len(data.quad):
            ax.plot(data.quad.t, data.quad.v[:, i], lw=1.0, label=f'{lab}_Q')
        if len(data.load):
            ax.plot(data.load.t, data.load.v[:, i], lw=0.9, alpha=0.8, label=f'{lab}_L')
        _step(ax, data.reference, i, data.t_end, color='k', ls='--', lw=0.9,
              label=f'{lab}_ref')
        sp = data.solver.v[:, 5 + i] if len(data.solver) else np.zeros(0)
        if np.any(np.isfinite(sp)):
            # The shaped set point the tracking law followed (nan outside Auto and Manual).
            ax.plot(data.solver.t, sp, color='0.4', ls=':', lw=1.0, label=f'{lab}_sp')
    _finish_time_stack(save, fig, axes, [f'{lab} [m]' for lab in 'xyz'],
                       f'{title}: quadrotor and load position ({data.sources.get("quad")})',
                       'position.png')

    fig, ax = plt.subplots(figsize=(9, 3.8))
    _bands(ax, data)
    if len(data.swing):
        ax.plot(data.swing.t, np.rad2deg(data.swing.v[:, 0]), lw=1.0, label='theta_L')
        ax.plot(data.swing.t, np.rad2deg(data.swing.v[:, 1]), lw=1.0, label='phi_L')
    if len(data.swing_est) and data.swing is not data.swing_est:
        ax.plot(data.swing_est.t, np.rad2deg(data.swing_est.v[:, 0]), ':', lw=0.8,
                label='theta_L (estimate)')
        ax.plot(data.swing_est.t, np.rad2deg(data.swing_est.v[:, 1]), ':', lw=0.8,
                label='phi_L (estimate)')
    _finish_time_plot(save, fig, ax, 'swing [deg]', f'{title}: swing angles', 'swing.png')

    lim = math.degrees(bounds['angle_max_rad'])
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for j, (ax, lab, col) in enumerate(((axes[0], 'phi', 1), (axes[1], 'theta', 2))):
        _bands(ax, data)
        if len(data.attitude):
            ax.plot(data.attitude.t, np.rad2deg(data.attitude.v[:, j]), lw=0.9, label=lab)
        if len(data.command):
            ax.plot(data.command.t, np.rad2deg(data.command.v[:, col]), lw=0.9, alpha=0.85,
                    label=f'{lab}_ref')
        ax.axhline(lim, color='r', ls='--', lw=0.8, label='bound')
        ax.axhline(-lim, color='r', ls='--', lw=0.8)
    _finish_time_stack(save, fig, axes, ['phi [deg]', 'theta [deg]'],
                       f'{title}: attitude and references', 'attitude.png')

    fig, ax = plt.subplots(figsize=(9, 3.8))
    _bands(ax, data)
    if len(data.command):
        ax.plot(data.command.t, data.command.v[:, 0], lw=0.9, label='commanded f')
    if len(data.thrust_true):
        ax.plot(data.thrust_true.t, data.thrust_true.v[:, 0], lw=0.8, alpha=0.7,
                label='applied f (sim)')
    ax.axhline(bounds['thrust_min_n'], color='r', ls='--', lw=0.8, label='bounds')
    ax.axhline(bounds['thrust_max_n'], color='r', ls='--', lw=0.8)
    _finish_time_plot(save, fig, ax, 'thrust [N]', f'{title}: thrust', 'thrust.png',
                      loc='center right')

    fig, ax = plt.subplots(figsize=(9, 3.8))
    _bands(ax, data)
    if len(data.solver):
        ax.plot(data.solver.t, data.solver.v[:, 0], lw=0.8, label='solve time')
        fb = data.solver.v[:, 3] >= 0.5
        if np.any(fb):
            ax.plot(data.solver.t[fb], data.solver.v[fb, 0], 'rx', ms=5, label='fallback')
    _finish_time_plot(save, fig, ax, 'solve time [ms]', f'{title}: controller computation',
                      'solver.png', loc='center right')

    fig, ax = plt.subplots(figsize=(6, 6))
    if len(data.quad):
        ax.plot(data.quad.v[:, 0], data.quad.v[:, 1], lw=1.0, label='quadrotor')
    if len(data.load):
        ax.plot(data.load.v[:, 0], data.load.v[:, 1], lw=0.8, alpha=0.8, label='load')
    if len(data.reference):
        ax.plot(data.reference.v[:, 0], data.reference.v[:, 1], 'k+--', lw=0.6, ms=9,
                label='targets')
    if len(data.solver) and np.any(np.isfinite(data.solver.v[:, 5])):
        ax.plot(data.solver.v[:, 5], data.solver.v[:, 6], color='0.4', ls=':', lw=1.0,
                label='shaped set point')
    ax.set_xlabel('x (east) [m]')
    ax.set_ylabel('y (north) [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f'{title}: top view')
    save(fig, 'xy.png')

    if data.command_lat_ms.size:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        traced = data.command_lat_ms[data.command_traced]
        other = data.command_lat_ms[~data.command_traced]
        if traced.size:
            ax.hist(traced, bins=50, alpha=0.8, label='mocap -> command (traced)')
        if other.size:
            ax.hist(other, bins=50, alpha=0.5, label='predicted steps')
        ax.set_xlabel('command receive time - stamp [ms]')
        ax.set_ylabel('commands')
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_title(f'{title}: latency')
        save(fig, 'latency.png')
    return save.paths

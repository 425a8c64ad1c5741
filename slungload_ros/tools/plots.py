"""Figures like the thesis's Figs. 3-4 to 3-10 from an offline closed-loop trace."""

import os

import numpy as np

__all__ = ['plot_trace', 'FigureSaver']


def _mpl():
    """matplotlib.pyplot with the file-only Agg backend (no display on the station)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


class FigureSaver:
    """Writes figures as PNGs into one folder (created) and lists their paths.

    Args:
        plt: ``matplotlib.pyplot`` (from :func:`_mpl`).
        outdir: Output folder.
        dpi: Resolution of the PNGs [dots per inch].
    """

    def __init__(self, plt, outdir: str, dpi: int):
        self._plt = plt
        self._outdir = outdir
        self._dpi = dpi
        self.paths = []
        os.makedirs(outdir, exist_ok=True)

    def __call__(self, fig, name: str) -> str:
        """Lay out, write ``<outdir>/<name>`` and close ``fig``; returns the path."""
        path = os.path.join(self._outdir, name)
        fig.tight_layout()
        fig.savefig(path, dpi=self._dpi)
        self._plt.close(fig)
        self.paths.append(path)
        return path


def _label_time_plot(ax, ylabel: str, title: str, **legend) -> None:
    """Axis labels (time on x), title, legend (``legend``: its keywords) and grid."""
    ax.set_ylabel(ylabel)
    ax.set_xlabel('time [s]')
    ax.set_title(title)
    ax.legend(**legend)
    ax.grid(alpha=0.3)


def plot_trace(trace, outdir: str, title: str) -> list:
    """Write positions, swing, attitude and inputs-with-bounds PNGs; return their paths."""
    plt = _mpl()
    save = FigureSaver(plt, outdir, 110)
    t = trace.t

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (ax, lab) in enumerate(zip(axes, 'xyz')):
        ax.plot(t, trace.x[:, i], label=f'{lab}_Q')
        ax.plot(t, trace.load[:, i], label=f'{lab}_L', alpha=0.7)
        ax.plot(t, trace.ref[:, i], 'k--', label=f'{lab}_ref')
        ax.set_ylabel(f'{lab} [m]')
        ax.legend(loc='best', fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f'{title}: quadrotor and load position')
    axes[-1].set_xlabel('time [s]')
    save(fig, 'position.png')

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.rad2deg(trace.x[:, 3]), label='theta_L')
    ax.plot(t, np.rad2deg(trace.x[:, 4]), label='phi_L')
    _label_time_plot(ax, 'swing [deg]', f'{title}: swing angles')
    save(fig, 'swing.png')

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    lim = np.rad2deg(trace.u_max[1])
    for ax, i, lab in ((axes[0], 0, 'phi'), (axes[1], 1, 'theta')):
        ax.plot(t, np.rad2deg(trace.attitude[:, i]), label=lab)
        ax.plot(t, np.rad2deg(trace.u[:, i + 1]), label=f'{lab}_ref', alpha=0.8)
        ax.axhline(lim, color='r', ls='--', lw=0.8)
        ax.axhline(-lim, color='r', ls='--', lw=0.8, label='bound')
        ax.set_ylabel('[deg]')
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].set_title(f'{title}: attitude and references')
    axes[-1].set_xlabel('time [s]')
    save(fig, 'attitude.png')

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, trace.u[:, 0], label='applied f')
    if np.any(np.isfinite(trace.u_hat[:, 0])):
        ax.plot(t, trace.u_hat[:, 0], label='estimated u_hat f', alpha=0.8)
    ax.axhline(trace.u_min[0], color='r', ls='--', lw=0.8, label='bounds')
    ax.axhline(trace.u_max[0], color='r', ls='--', lw=0.8)
    _label_time_plot(ax, 'thrust [N]', f'{title}: thrust', fontsize=8)
    save(fig, 'thrust.png')

    if np.any(trace.disturbance != 0):
        fig, ax = plt.subplots(figsize=(8, 3.5))
        ax.plot(t, np.rad2deg(trace.disturbance[:, 1]), label='disturbance on phi_ref')
        ax.plot(t, np.rad2deg(trace.u[:, 1]), label='phi_ref applied')
        _label_time_plot(ax, '[deg]', f'{title}: input disturbance and counter-action',
                         fontsize=8)
        save(fig, 'disturbance.png')
    return save.paths

"""Progress lines for long commands: on a terminal only, and never with --json."""

import sys
import time

__all__ = ['Progress']


class Progress:
    """A one-line progress bar on stderr, shown only when stderr is a terminal.

    Args:
        label: What is running.
        enabled: False silences it (``--json``).
        stream: Where to draw (stderr by default, so stdout stays machine-readable).
    """

    def __init__(self, label: str, enabled: bool = True, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = enabled and hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.label = label
        self.t0 = time.monotonic()

    def phase(self, text: str) -> None:
        """Print a phase line (e.g. 'starting sim', 'taking off')."""
        if self.enabled:
            self.stream.write(f'\r\033[K[{time.monotonic() - self.t0:6.1f} s] {text}\n')
            self.stream.flush()

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        n = int(30 * min(max(fraction, 0.0), 1.0))
        self.stream.write(f'\r{self.label} [{"#" * n}{"." * (30 - n)}] {fraction * 100:5.1f} %')
        if fraction >= 1.0:
            self.stream.write('\n')
        self.stream.flush()

"""The one exception hierarchy of the core, the links and the simulator."""

__all__ = ['SlungLoadError', 'ParameterError', 'ShapeError', 'SolverError', 'TransitionError']


class SlungLoadError(Exception):
    """Base class of every error raised on purpose by slungload_ros."""


class ParameterError(SlungLoadError, ValueError):
    """A configuration value is missing or invalid; the message names the parameter."""


class ShapeError(SlungLoadError, ValueError):
    """An array has the wrong shape; the message gives the expected and the actual shape."""


class SolverError(SlungLoadError, RuntimeError):
    """A QP could not be solved (infeasible, not converged or over its time budget)."""


class TransitionError(SlungLoadError):
    """A mission event is not allowed in the current state."""


def check_shape(name, array, shape):
    """Raise :class:`ShapeError` unless ``array.shape == shape``.

    Args:
        name: What the array is, for the message.
        array: The array to check (anything with ``.shape``).
        shape: The expected shape.
    """
    actual = getattr(array, 'shape', None)
    if actual != tuple(shape):
        raise ShapeError(f'{name}: expected shape {tuple(shape)}, got {actual}')

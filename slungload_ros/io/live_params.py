"""Flat parameter values that change at run time only as a whole and only when valid.

A node's threads read its parameters while ``ros2 param set`` changes them. :class:`LiveParams`
holds the flat dict and replaces it, never mutates it, so a reader that took
:attr:`LiveParams.values` once sees one consistent set; a proposed change that fails the
node's cross-key check (e.g. an error threshold above the warn one) is refused with the
check's reason and changes nothing.
"""

from typing import Callable, Mapping, Optional

from ..core.errors import ParameterError

__all__ = ['LiveParams']


class LiveParams:
    """The current flat parameters of a node and the check every change must pass.

    Args:
        values: The start-up values (key -> value).
        check: Raises :class:`ParameterError` for an invalid set of values.

    Raises:
        ParameterError: The start-up values fail ``check``.
    """

    def __init__(self, values: Mapping[str, object], check: Callable[[dict], None]):
        self._check = check
        start = dict(values)
        check(start)
        self._values = start

    @property
    def values(self) -> dict:
        """The current values (a dict that is replaced on a change, never modified)."""
        return self._values

    def __call__(self) -> dict:
        """The current values, for code that takes a parameter getter."""
        return self._values

    def propose(self, changes: Mapping[str, object]) -> Optional[str]:
        """Apply ``changes`` if the result passes the check.

        Keys the node does not hold are ignored (another callback of the node owns them).

        Returns:
            None when applied, else the reason of the refusal (nothing changed).
        """
        trial = dict(self._values)
        for key, value in changes.items():
            if key in trial:
                trial[key] = value
        try:
            self._check(trial)
        except ParameterError as exc:
            return str(exc)
        self._values = trial
        return None

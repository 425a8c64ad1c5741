"""Configuration helpers the link endpoints and the simulated vehicle and server share.

* :func:`params_under` walks the flat ``prefix.field`` parameters of one configuration and
  refuses a field it does not know, so that a typo cannot leave a default silently in place;
* :func:`config_from_params` builds a configuration dataclass from them by field type;
* :func:`parse_host_port` reads a 'HOST:PORT' value;
* :class:`MavlinkLinkConfig` holds the checks of the MAVLink settings both ends of the link
  have (system/component ids, autopilot profile and thrust semantics, signing link id), so the
  ground-station endpoint and the simulated vehicle refuse the same values the same way.
"""

from dataclasses import fields
import math
from typing import Any, Collection, Iterator, Mapping, Sequence, Tuple

from ..core.errors import ParameterError
from .mavlink_codec import MavlinkCodec
from .mavlink_profiles import check_profile, uses_climb_rate

__all__ = ['params_under', 'config_from_params', 'parse_host_port', 'MavlinkLinkConfig']


def params_under(p: Mapping[str, Any], prefix: str, known: Collection[str], what: str,
                 strict: bool = True) -> Iterator[Tuple[str, str, Any]]:
    """(key, field, value) of every key of ``p`` that starts with ``prefix``.

    Args:
        p: Flat parameters (``{'mavlink.url': ...}``); keys outside ``prefix`` are skipped.
        prefix: Prefix of the configuration's keys, with its trailing dot.
        known: Field names the configuration has.
        what: What an unknown key is not, for the message ('fault parameter').
        strict: False skips unknown fields instead of refusing them.

    Raises:
        ParameterError: ``'<key>: unknown <what>'`` for a field not in ``known`` (if strict).
    """
    for key, value in p.items():
        if not key.startswith(prefix):
            continue
        name = key[len(prefix):]
        if name in known:
            yield key, name, value
        elif strict:
            raise ParameterError(f'{key}: unknown {what}')


def config_from_params(cls, p: Mapping[str, Any], prefix: str):
    """Build the dataclass ``cls`` from flat ROS-style parameters ``prefix + field``.

    Missing keys keep their defaults. Unknown keys under ``prefix`` are an error, so a typo
    cannot silently leave a default in place. Values are converted to the field's type
    (str, int, float); a bool is never taken for a number.

    Raises:
        ParameterError: Naming the parameter that is unknown or has a bad value.
    """
    types = {f.name: f.type for f in fields(cls)}
    kwargs = {}
    for key, fname, value in params_under(p, prefix, types, 'parameter'):
        ftype = types[fname]
        ftype = ftype if isinstance(ftype, str) else getattr(ftype, '__name__', str(ftype))
        if ftype == 'str':
            if not isinstance(value, str):
                raise ParameterError(f'{key}: expected a string, got {value!r}')
            kwargs[fname] = value
        elif ftype == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(f'{key}: expected an integer, got {value!r}')
            kwargs[fname] = int(value)
        elif ftype == 'float':
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{key}: expected a number, got {value!r}')
            kwargs[fname] = float(value)
        else:
            kwargs[fname] = value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        # The configuration names its own default prefix; the caller's may differ.
        msg = str(exc)
        default = getattr(cls, '_PREFIX', '')
        if default and msg.startswith(default):
            msg = prefix + msg[len(default):]
        raise ParameterError(msg) from None


def parse_host_port(value: str, name: str, min_port: int = 1) -> Tuple[str, int]:
    """Split 'HOST:PORT' (IPv4 host or name, port ``min_port``..65535) into (host, port).

    Args:
        value: The parameter value.
        name: The parameter, for the message.
        min_port: Lowest port accepted: 0 where binding lets the kernel pick a free port.

    Raises:
        ParameterError: Naming ``name`` if the value is malformed.
    """
    host, sep, port = str(value).rpartition(':')
    try:
        port_i = int(port)
    except ValueError:
        port_i = -1
    if not sep or not host or ':' in host or not min_port <= port_i <= 65535:
        raise ParameterError(f"{name}: expected 'HOST:PORT' with a port in {min_port}..65535, "
                             f'got {value!r}')
    return host, port_i


class MavlinkLinkConfig:
    """Base of the MAVLink configurations of both ends of the link (frozen dataclasses).

    A subclass sets ``_PREFIX`` (its parameters' prefix, for messages and
    :meth:`from_params`) and has the fields ``profile``, ``ardupilot_thrust_mode``,
    ``climb_rate_hover_thrust_n``, ``climb_rate_span_n``, ``signing_key_file`` and
    ``signing_link_id``.
    """

    _PREFIX = ''

    def check_link(self, ids: Sequence[Tuple[str, int]], positive: Sequence[str],
                   non_negative: Sequence[str]) -> None:
        """Check the settings both ends share and the subclass's own ids and durations.

        Args:
            ids: (field, lowest value) of each MAVLink id field (highest: 255); the signing
                link id (0..255) is always checked.
            positive: Number fields that must be finite and > 0 (``climb_rate_span_n`` is
                always checked).
            non_negative: Number fields that must be finite and >= 0.

        Raises:
            ParameterError: Naming the first parameter with a bad value.
        """
        pre = self._PREFIX
        for name, lo in tuple(ids) + (('signing_link_id', 0),):
            value = getattr(self, name)
            if not lo <= value <= 255:
                raise ParameterError(f'{pre}{name}: must be in [{lo}, 255], got {value}')
        check_profile(pre, self.profile, self.ardupilot_thrust_mode,
                      self.climb_rate_hover_thrust_n)
        for name in tuple(positive) + ('climb_rate_span_n',):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f'{pre}{name}: must be > 0, got {value}')
        for name in non_negative:
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f'{pre}{name}: must be >= 0, got {value}')

    def make_codec(self, system: int, component: int) -> MavlinkCodec:
        """The link's MAVLink 2 codec: own ids ``system``/``component``, signing with the key
        of ``signing_key_file`` ('' = off) and ``signing_link_id``.

        Raises:
            ParameterError: Naming ``<prefix>signing_key_file`` if the key file is unusable.
        """
        return MavlinkCodec.for_link(system, component, self.signing_key_file,
                                     self.signing_link_id, self._PREFIX + 'signing_key_file')

    @property
    def uses_climb_rate(self) -> bool:
        """True when the thrust field is an ArduPilot climb-rate command."""
        return uses_climb_rate(self.profile, self.ardupilot_thrust_mode)

    @classmethod
    def from_params(cls, p: Mapping[str, Any], prefix: str = ''):
        """Build from flat ROS-style parameters (``<prefix><field>``; default ``_PREFIX``).

        Raises:
            ParameterError: Naming the parameter that is unknown or has a bad value.
        """
        return config_from_params(cls, p, prefix or cls._PREFIX)

"""Dataclass defaults taken from the parameter schema, so that each default is written once.

A configuration dataclass that a node or the simulator builds from flat parameters names its
fields and their types; :func:`schema_defaults` fills in each field's default from the schema
key it stands for (``prefix + field``, or a key given by name), so ``Config()`` for standalone
use and a node started without that key agree by construction, and :func:`schema_kwargs`
picks the same keys out of checked parameter values to build one.
"""

from typing import Any, Callable, Dict, Mapping, Optional, TypeVar

from .schema import load_schema

__all__ = ['schema_defaults', 'schema_kwargs', 'schema_values']

T = TypeVar('T')


def schema_defaults(prefix: str, keys: Optional[Mapping[str, str]] = None
                    ) -> Callable[[T], T]:
    """Class decorator, placed below ``@dataclass``: fields take their schema defaults.

    Each annotated field that has no default of its own gets the schema default of the key
    ``keys[field]`` if given, else ``prefix + field``; a list default becomes a tuple (a
    dataclass default must be immutable). A field with its own default (a nested
    configuration, a value no parameter sets) keeps it.

    Args:
        prefix: Key prefix of the fields ('sim.mavlink.').
        keys: Fields whose key is not ``prefix + field`` (``{'battery_cells':
            'sim.battery.cells'}``).

    Raises:
        TypeError: A field without a default whose key the schema does not declare (a typo
            would otherwise only show when the class is built without that argument).
    """
    def apply(cls: T) -> T:
        defs = load_schema().defs
        cls._SCHEMA_KEYS = {}
        for name in cls.__dict__.get('__annotations__', {}):
            if name.startswith('_') or name in cls.__dict__:
                continue
            key = (keys or {}).get(name, prefix + name)
            if key not in defs:
                raise TypeError(f'{cls.__name__}.{name}: {key} is not in the parameter schema')
            setattr(cls, name, _immutable(defs[key].default))
            cls._SCHEMA_KEYS[name] = key
        return cls
    return apply


def schema_kwargs(cls, values: Mapping[str, Any]) -> Dict[str, Any]:
    """``{field: values[key]}`` for each field of ``cls`` that :func:`schema_defaults` gave
    a schema key (lists as tuples); fields with defaults of their own are left out.

    Args:
        cls: A class decorated with :func:`schema_defaults`.
        values: Checked flat parameters holding every key of ``cls`` (schema defaults filled
            in, e.g. by :func:`~slungload_ros.params.schema.resolve`).
    """
    return {name: _immutable(values[key]) for name, key in cls._SCHEMA_KEYS.items()}


def schema_values(cls, p: Mapping[str, Any]) -> Dict[str, Any]:
    """``{field: value}`` for each schema field of ``cls`` from flat parameters ``p``.

    A key ``p`` holds is checked by its schema declaration (type, range, choices); a key it
    lacks takes the schema default. Unlike :func:`schema_kwargs`, ``p`` may be partial (a
    test, or a caller holding only some keys).

    Raises:
        ParameterError: A value of the wrong type, out of range or not one of the choices,
            naming its key.
    """
    defs = load_schema().defs
    return {name: _immutable(defs[key].check(p[key]) if key in p else defs[key].default)
            for name, key in cls._SCHEMA_KEYS.items()}


def _immutable(value: Any) -> Any:
    # A dataclass default must be immutable, and a frozen configuration holds tuples.
    return tuple(value) if isinstance(value, list) else value

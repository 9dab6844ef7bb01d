"""The one parameter loader of the stack: a parameter dataclass from a yaml file or a rosparam dict.

One convention everywhere (nodes pass their private rosparam dict, libraries and the batch SIL the
node's yaml file): an unknown key is an error that names the file (or parameter namespace) and the
key; a missing key keeps the dataclass default; a field whose default is itself a parameter
dataclass is a nested section loaded the same way; the class's own ``validate(origin)``, if it has
one, checks the values, once, in one place.

    params = load_params_yaml(PlannerParams, CONFIG_DIR / "planner.yaml")      # library, batch SIL
    params = params_from_dict(PlannerParams, rospy.get_param("~planner"),
                              origin=rospy.resolve_name("~planner"))            # node
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import yaml


class ParameterError(ValueError):
    """A parameter file or namespace that does not fit its dataclass (names the origin and key)."""


def _coerce(value, default, origin, key):
    """Bring yaml/rosparam scalars to the type of the field's default where that is unambiguous."""
    if isinstance(default, bool) or default is None or value is None:
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, float) and isinstance(value, str):
        try:
            return float(value)   # rosparam passes ".inf" / "1e-3" through as strings
        except ValueError:
            raise ParameterError(f"{origin}: '{key}' must be a number, got {value!r}") from None
    return value


def params_from_dict(cls, values: dict | None, origin: str, overrides: dict | None = None, ignore=()):
    """An instance of dataclass ``cls`` from ``values`` (a mapping read from ``origin``).

    ``overrides`` replace values (None entries are skipped, e.g. unset command-line flags);
    ``ignore`` lists top-level keys that are documentation only or belong to someone else.
    """
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ParameterError(f"{origin}: expected a mapping of parameters, got {type(values).__name__}")
    values = {k: v for k, v in values.items() if k not in ignore}
    values.update({k: v for k, v in (overrides or {}).items() if v is not None})
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ParameterError(f"{origin}: unknown key(s) {unknown}; known: {sorted(known)}")
    kwargs = {}
    for name, f in known.items():
        default = (f.default if f.default is not dataclasses.MISSING
                   else f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
        if name not in values:
            if default is dataclasses.MISSING:
                raise ParameterError(f"{origin}: missing required parameter '{name}'")
            kwargs[name] = default
            continue
        value = values[name]
        if dataclasses.is_dataclass(default) and not isinstance(default, type):
            value = params_from_dict(type(default), value, f"{origin}/{name}")
        elif default is not dataclasses.MISSING:
            value = _coerce(value, default, origin, name)
        kwargs[name] = value
    validate = getattr(cls, "validate", None)
    if not callable(validate):
        try:
            return cls(**kwargs)   # the dataclass checks itself (__post_init__)
        except TypeError as exc:
            raise ParameterError(f"{origin}: {exc}") from None
    # a class with validate(origin) is checked there, once, with errors naming the origin
    params = cls.__new__(cls)
    for name, value in kwargs.items():
        object.__setattr__(params, name, value)
    params.validate(origin)
    return params


def read_yaml_mapping(path, what: str = "parameter") -> dict:
    """The top-level mapping of a yaml file, with errors that name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: not valid yaml: {exc}") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ParameterError(f"{path}: expected a mapping at top level, got {type(doc).__name__}")
    return doc


def load_params_yaml(cls, path, what: str = "parameter", ignore=(), overrides=None, section: str | None = None):
    """An instance of dataclass ``cls`` from the yaml at ``path`` (``what`` names it in errors).

    ``section``: load only that top-level key of the file (e.g. the ``intersection`` section of
    autonomy.yaml); ``ignore`` and ``overrides`` as in :func:`params_from_dict`.
    """
    doc = read_yaml_mapping(path, what)
    origin = str(path)
    if section is not None:
        doc, origin = doc.get(section) or {}, f"{path}:{section}"
    return params_from_dict(cls, doc, origin, overrides=overrides, ignore=ignore)


def require_finite(origin: str, **values) -> None:
    """Raise naming ``origin`` and the key unless every value is a finite number."""
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParameterError(f"{origin}: '{key}' must be a finite number, got {value!r}")

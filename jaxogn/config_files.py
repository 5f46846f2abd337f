"""Configs from files and ``section.field=value`` overrides, layered over the presets.

A config file holds ``TrainConfig`` fields at the top level and the ``agent`` and
``repr`` sections as tables (TOML ``[agent]``, YAML mappings, JSON objects)::

    preset = "smoke"
    num_seeds = 3
    task = { episode_time = 5.0 }
    [agent]
    algo = "sac"
    hidden = [256, 256]

A run's own ``config.json`` is one such file, so any run can be trained again.
``resolve(layers)`` merges override layers in order (later wins) over the defaults
of the method and preset that the layers name, checks every field name and type
against the dataclasses (so fields added to them later work unnamed here), and
validates the result. Every problem is a ``ConfigError`` with a one-line reason.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import json
import re
import tomllib
import types
import typing
from pathlib import Path

from jaxogn.config import AgentConfig, ConfigError, ReprConfig, TrainConfig, make_config, validate

#: The sub-config sections of ``TrainConfig``: field name -> dataclass.
SECTIONS = {"agent": AgentConfig, "repr": ReprConfig}
#: Keys a run's config.json records beside the config (``jaxogn.experiment.rundir``).
RECORD_KEYS = ("method", "jaxogn_version", "sweep")
#: ``make_config`` arguments that name a field of a section, not of ``TrainConfig``.
_SECTION_ARGUMENTS = {"algo": ("agent", "algo"), "repr": ("repr", "kind")}


def identity_fields() -> dict[str, tuple[tuple[str | None, str], object]]:
    """The arguments of ``make_config`` that pick the defaults the layers override
    (algo, repr, preset, and any added later): name -> ((section or None, field),
    default)."""
    out = {}
    for name, p in inspect.signature(make_config).parameters.items():
        if p.kind is p.VAR_KEYWORD or name in ("agent", "representation"):
            continue
        out[name] = (_SECTION_ARGUMENTS.get(name, (None, name)), p.default)
    return out


def load_file(path) -> dict:
    """The override layer of a .toml, .yaml/.yml or .json config file (nested dict);
    a run's record keys (``RECORD_KEYS``) are dropped."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"config file {path}: {e.strerror or e}") from None
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(text)
        elif suffix in (".yaml", ".yml"):
            data = _yaml_load(text)
        elif suffix == ".json":
            data = json.loads(text)
        else:
            raise ConfigError(f"config file {path}: use .toml, .yaml, .yml or .json")
    except (tomllib.TOMLDecodeError, ValueError) as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"config file {path}: {' '.join(str(e).split())}") from None
    except Exception as e:  # noqa: BLE001 - yaml.YAMLError without importing yaml here
        raise ConfigError(f"config file {path}: {' '.join(str(e).split())}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path}: expected a table of config fields")
    return {k: v for k, v in data.items() if k not in RECORD_KEYS}


#: YAML 1.2 floats: PyYAML (YAML 1.1) reads ``1e-3`` (no dot) as a string.
_YAML_FLOAT = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?|[0-9][0-9_]*[eE][-+]?[0-9]+"
    r"|\.[0-9_]+(?:[eE][-+]?[0-9]+)?|\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"
)


def _yaml_load(text: str):
    """``text`` parsed by PyYAML's safe loader, with YAML 1.2 floats."""
    try:
        import yaml
    except ModuleNotFoundError:
        raise ConfigError(
            "YAML config files need PyYAML: pip install 'jaxogn[yaml]' (or use TOML)"
        ) from None

    class Loader(yaml.SafeLoader):
        """SafeLoader that also reads exponent-only numbers as floats."""

    Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML_FLOAT, list("-+0123456789."))
    return yaml.load(text, Loader=Loader)


def parse_value(text: str):
    """A ``--set`` value: a JSON literal (``1e-3``, ``true``, ``null``, ``[256, 256]``,
    ``{"wind": {}}``), else a TOML literal (``{ wind = {} }``), else the text itself."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def parse_set(items) -> dict:
    """``["agent.gamma=0.98", "num_seeds=3"]`` -> the override layer
    ``{"agent": {"gamma": 0.98}, "num_seeds": 3}``."""
    layer: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        keys = name.strip().split(".")
        if not sep or not all(keys):
            raise ConfigError(
                f"--set {item!r}: expected section.field=value, e.g. agent.gamma=0.98"
            )
        node = layer
        for key in keys[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: {key} is set to a value and a table")
        node[keys[-1]] = parse_value(text)
    return layer


def merge(base: dict, layer: dict) -> dict:
    """``base`` with ``layer`` laid over it, tables merged key by key (a fresh dict)."""
    out = copy.deepcopy(base)
    for key, value in layer.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _identity(layers: list[dict]) -> dict:
    """``make_config``'s default-picking arguments, each as named by the last layer
    that names it."""
    fields = identity_fields()
    found = {name: default for name, (_, default) in fields.items()}
    for layer in layers:
        for name, ((section, field), default) in fields.items():
            table = layer.get(section, {}) if section else layer
            if isinstance(table, dict) and field in table:
                found[name] = table[field]
                if not isinstance(found[name], type(default)):
                    raise ConfigError(
                        f"{name} must be {_type_name(type(default))}, got {found[name]!r}"
                    )
    return found


def resolve(layers: list[dict]) -> TrainConfig:
    """The validated ``TrainConfig`` of override ``layers`` (nested dicts, later wins)
    over the defaults of the algorithm, representation, preset (...) they name."""
    data = make_config(**_identity(layers)).to_dict()
    for layer in layers:
        check_layer(layer)
        data = merge(data, layer)
    return validate(_build(TrainConfig, data, ""))


def check_layer(layer: dict) -> None:
    """Every key of ``layer`` names a field (of ``TrainConfig``, or of its section)."""
    _check_names(TrainConfig, layer, "")


def _check_names(cls, table: dict, prefix: str) -> None:
    fields = {f.name for f in dataclasses.fields(cls)}
    for key, value in table.items():
        if key not in fields:
            where = f"of {prefix.rstrip('.')} " if prefix else ""
            known = ", ".join(sorted(fields))
            raise ConfigError(f"unknown config field {prefix}{key}; fields {where}are: {known}")
        if key in SECTIONS and cls is TrainConfig:
            if not isinstance(value, dict):
                raise ConfigError(f"{key} must be a table of fields, got {value!r}")
            _check_names(SECTIONS[key], value, f"{key}.")


def _build(cls, data: dict, prefix: str):
    """``cls`` from a dict of all its fields, each checked against its type hint."""
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        value = data[f.name]
        if f.name in SECTIONS and cls is TrainConfig:
            values[f.name] = _build(SECTIONS[f.name], value, f"{f.name}.")
        else:
            values[f.name] = _typed(f"{prefix}{f.name}", value, hints[f.name])
    return cls(**values)


def _typed(name: str, value, hint):
    """``value`` as type ``hint`` (int as float, list as tuple), else ``ConfigError``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        for option in args:
            try:
                return _typed(name, value, option)
            except ConfigError:
                continue
        raise _wrong_type(name, value, hint)
    if hint is type(None):
        if value is None:
            return None
        raise _wrong_type(name, value, hint)
    if origin is tuple:
        try:
            return tuple(_typed(name, v, args[0]) for v in value)
        except (ConfigError, TypeError):
            raise _wrong_type(name, value, hint) from None
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint is int and isinstance(value, bool):
        raise _wrong_type(name, value, hint)
    if not isinstance(value, origin or hint):
        raise _wrong_type(name, value, hint)
    return value


def _wrong_type(name: str, value, hint) -> ConfigError:
    return ConfigError(f"{name} must be {_type_name(hint)}, got {value!r}")


def _type_name(hint) -> str:
    """'a float', 'a list of int', 'a float or null' for a field's type hint."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in args)
    if hint is type(None):
        return "null"
    if origin is tuple:
        return f"a list of {args[0].__name__}"
    names = {bool: "true or false", dict: "a table", int: "an integer", float: "a number"}
    return names.get(hint, f"a {getattr(hint, '__name__', hint)}")

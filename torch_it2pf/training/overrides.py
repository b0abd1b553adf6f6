"""Config dataclasses from a JSON/YAML file plus LeRobot-style dotted command-line overrides.

``--config FILE`` loads a nested dict; then every ``--a.b.c VALUE`` (or ``--a.b.c=VALUE``) sets
``a -> b -> c``; the merged dict is turned into the config dataclass field by field, converting
command-line strings to the annotated types (``int``, ``float``, ``bool``, ``X | None``, lists as
``a,b`` or ``[a, b]``, ``dict[str, Dataclass]``). The ``model`` section is flat: ``name`` picks a
registry model and every other key is a field of that model's config class
(:func:`torch_it2pf.registry.config_class`), converted to its annotated type.

draccus (lerobot's parser) keys polymorphic sections on ``--x.type`` and needs one registered
dataclass per choice; the model fields here depend on ``--model.name`` and are checked against the
registry's own config classes, so this small parser is used instead. Unknown options, wrong types
and missing values raise ``ValueError`` naming the valid options. The command line itself
(``--help``, tokens, ``--config``) is :mod:`torch_it2pf.training.command_line`.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from pathlib import Path

import yaml

from torch_it2pf.data.selection import split_top_level
from torch_it2pf.registry import MODEL_NAMES, config_class
from torch_it2pf.training.config import ModelConfig

__all__ = ["build_config", "load_config_file", "merge_configs", "option_rows"]

_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def load_config_file(path: str | Path) -> dict:
    """The nested dict of a ``.json``, ``.yaml`` or ``.yml`` config file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {path} does not exist")
    try:
        data = (
            json.loads(path.read_text())
            if path.suffix == ".json"
            else yaml.safe_load(path.read_text())
        )
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise ValueError(
            f"config file {path} does not parse: {' '.join(str(err).split())}"
        ) from err
    if not isinstance(data, dict):
        raise ValueError(f"config file {path} must hold a mapping of options")
    return data


def option_rows(cls: type, prefix: str = "") -> list[tuple[str, str]]:
    """``(option, description)`` of every leaf option of config ``cls``."""
    hints, rows, docs = typing.get_type_hints(cls), [], _attribute_docs(cls)
    for f in dataclasses.fields(cls):
        hint, name = _strip_none(hints[f.name]), f"--{prefix}{f.name}"
        args = typing.get_args(hint)
        if hint is ModelConfig:
            rows += _model_rows(name)
        elif dataclasses.is_dataclass(hint):
            rows += option_rows(hint, f"{prefix}{f.name}.")
        elif typing.get_origin(hint) is dict and args and dataclasses.is_dataclass(args[1]):
            docs, item_hints = _attribute_docs(args[1]), typing.get_type_hints(args[1])
            rows += [
                (
                    f"{name}.NAME.{g.name}",
                    f"{_type_name(item_hints[g.name])}, default {_default(g)!r}: "
                    + docs.get(g.name, f"{args[1].__name__}.{g.name}").replace("``", ""),
                )
                for g in dataclasses.fields(args[1])
            ]
        else:
            text = docs.get(f.name, "").replace("``", "")
            rows.append(
                (
                    name,
                    f"{_type_name(hint)}, default {_default(f)!r}" + (f": {text}" if text else ""),
                )
            )
    return rows


def _type_name(hint: object) -> str:
    return getattr(hint, "__name__", str(hint).replace("typing.", ""))


def _default(f: dataclasses.Field) -> object:
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _model_rows(option: str) -> list[tuple[str, str]]:
    """``--model.name`` and every field of every registry model's config, with the models that
    have it."""
    users: dict[type, list[str]] = {}
    for model in MODEL_NAMES:
        users.setdefault(config_class(model), []).append(model)
    rows = [
        (f"{option}.name", f"registry model, default gp_it2pfl; one of {', '.join(MODEL_NAMES)}")
    ]
    for cls, models in users.items():
        hints = typing.get_type_hints(cls)
        where = (
            models[0]
            if len(models) == 1
            else f"{models[0]}; {', '.join(models[1:])} preset some fields"
        )
        rows += [
            (
                f"{option}.{f.name}",
                f"{_type_name(hints[f.name])}, default {_default(f)!r} [{where}]",
            )
            for f in dataclasses.fields(cls)
        ]
    return rows


def _attribute_docs(cls: type) -> dict[str, str]:
    """``{field: description}`` from the ``Attributes:`` sections of a dataclass's docstring and
    its bases'."""
    docs: dict[str, str] = {}
    for base in reversed(cls.__mro__):
        docs.update(_own_attribute_docs(base))
    return docs


def _own_attribute_docs(cls: type) -> dict[str, str]:
    docs, name, inside = {}, None, False
    for line in (cls.__doc__ or "").splitlines():
        text = line.strip()
        if text == "Attributes:":
            inside = True
        elif inside and text:
            head, sep, rest = text.partition(": ")
            if sep and head.isidentifier():
                name, docs[head] = head, rest
            elif name is not None:
                docs[name] += " " + text
    return docs


def _options(cls: type, prefix: str = "") -> list[str]:
    return [option for option, _ in option_rows(cls, prefix)]


def _strip_none(hint: object) -> object:
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0] if len(rest) == 1 else hint
    return hint


def _coerce(value: object, hint: object, where: str) -> object:
    stripped = _strip_none(hint)
    if stripped is not hint:
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _coerce(value, stripped, where)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ValueError(f"--{where} is a section; set its fields as --{where}.FIELD VALUE")
        return build_config(hint, value, prefix=f"{where}.")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (list, tuple):
        if isinstance(value, str):
            items = split_top_level(value)
            wants_str = args and args[0] is str
            value = (
                items if wants_str or not value.strip().startswith("[") else yaml.safe_load(value)
            )
        if not isinstance(value, list | tuple):
            raise ValueError(f"--{where} must be a list, got {value!r}")
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ValueError(f"--{where} needs {len(args)} values, got {len(value)}")
            return tuple(_coerce(v, a, where) for v, a in zip(value, args, strict=True))
        item = args[0] if args else str
        out = [_coerce(v, item, where) for v in value]
        return tuple(out) if origin is tuple else out
    if origin is dict:
        if isinstance(value, str) and value.strip().startswith("{"):
            value = yaml.safe_load(value)  # a mapping given inline, as JSON or YAML
        if not isinstance(value, dict):
            raise ValueError(f"--{where} must be a mapping, set as --{where}.KEY.FIELD VALUE")
        return {k: _coerce(v, args[1], f"{where}.{k}") for k, v in value.items()}
    return _scalar(value, hint, where)


def _scalar(value: object, hint: object, where: str) -> object:
    try:
        if hint is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in _TRUE + _FALSE:
                return value.lower() in _TRUE
            raise ValueError
        if hint is int:
            if isinstance(value, bool) or isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if hint is float:
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if hint is str:
            if not isinstance(value, str):
                raise ValueError
            return value
    except (TypeError, ValueError):
        name = getattr(hint, "__name__", str(hint))
        raise ValueError(f"--{where} must be {name}, got {value!r}") from None
    return value


def _model_config(data: dict, where: str) -> ModelConfig:
    data = dict(data)
    name = data.pop("name", ModelConfig().name)
    cls = config_class(name)
    hints = typing.get_type_hints(cls)
    unknown = sorted(set(data) - set(hints))
    if unknown:
        raise ValueError(
            f"unknown option --{where}.{unknown[0]} for model {name!r}; valid: "
            + ", ".join(f"--{where}.{k}" for k in ("name", *hints))
        )
    return ModelConfig(
        name, {k: _model_value(k, v, hints[k], f"{where}.{k}") for k, v in data.items()}
    )


def _model_value(key: str, value: object, hint: object, where: str) -> object:
    """A model option converted to its type; GP-IT2PFL's ``antecedent_weights`` may also be a
    mapping ``{input column name: weight}``, resolved against the data's columns when the model
    is fitted (:func:`~torch_it2pf.training.trainer.weights_by_name`)."""
    if key == "antecedent_weights" and isinstance(value, str) and value.strip().startswith("{"):
        value = yaml.safe_load(value)
    if key == "antecedent_weights" and isinstance(value, dict):
        return {str(k): _scalar(v, float, f"{where}.{k}") for k, v in value.items()}
    return _coerce(value, hint, where)


def build_config(cls: type, data: dict, prefix: str = "") -> object:
    """An instance of config dataclass ``cls`` from a nested dict of (possibly string) values.

    Raises:
        ValueError: on an unknown option (listing the valid ones) or a value of the wrong type,
            or from the dataclass's own validation.
    """
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        raise ValueError(
            f"unknown option --{prefix}{unknown[0]}; valid options: "
            + ", ".join(_options(cls, prefix))
        )
    kwargs = {}
    for key, value in data.items():
        if hints[key] is ModelConfig:
            if not isinstance(value, dict):
                raise ValueError(f"--{prefix}{key} is a section: use --{prefix}{key}.name NAME")
            kwargs[key] = _model_config(value, f"{prefix}{key}")
        else:
            kwargs[key] = _coerce(value, hints[key], f"{prefix}{key}")
    return cls(**kwargs)


def merge_configs(base: dict, new: dict) -> dict:
    """``new`` laid over ``base``, nested dicts merged key by key."""
    out = dict(base)
    for key, value in new.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = merge_configs(out[key], value) if both else value
    return out

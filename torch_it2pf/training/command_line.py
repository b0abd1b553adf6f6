"""Command lines of the console scripts: ``--config FILE`` plus dotted ``--a.b VALUE`` options.

:func:`parse_args` turns ``argv`` into a config dataclass (:mod:`torch_it2pf.training.overrides`
does the typing and validation), ``-h``/``--help`` lists every option with its type and default,
and :func:`run_cli` turns any ``ValueError`` or ``OSError`` into one ``error: ...`` line on stderr
and exit status 2, so a user sees the message, not a traceback.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from torch_it2pf.parallel import RayConfig
from torch_it2pf.training.overrides import (
    build_config,
    load_config_file,
    merge_configs,
    option_rows,
)

__all__ = [
    "ParallelRecipeOptions",
    "RecipeOptions",
    "parse_args",
    "run_cli",
    "run_options_cli",
    "run_recipe_cli",
]


@dataclass
class RecipeOptions:
    """Options of a study run from a recipe: ``python -m MODULE RECIPE [--output-dir DIR]``.

    Attributes:
        recipe: the recipe file (JSON), the bare argument.
        output_dir: where results go instead of the recipe's output_dir.
    """

    recipe: str = ""
    output_dir: str | None = None

    def __post_init__(self) -> None:
        if not self.recipe:
            raise ValueError("give the recipe file, e.g. python -m MODULE trainers/RECIPE.json")


@dataclass
class ParallelRecipeOptions(RecipeOptions):
    """A recipe study whose independent runs are Ray tasks (``--ray.address``, ``--ray.off``,
    ``--ray.num_cpus``; :class:`~torch_it2pf.parallel.RayConfig`)."""

    ray: RayConfig = field(default_factory=RayConfig)


def _help(
    cls: type, prog: str, description: str, positional: Sequence[str], options_file: bool
) -> str:
    file_row = ("--config FILE", "JSON or YAML file of options; later options override it")
    rows = [*([file_row] if options_file else []), *option_rows(cls)]
    width = max(len(option) for option, _ in rows) + 2
    heads = "".join(f" {name.upper()}" for name in positional)
    file_usage = " [--config FILE]" if options_file else ""
    return "\n".join(
        [
            f"usage: {prog}{heads}{file_usage} [--OPTION VALUE ...]",
            "",
            description,
            "",
            "options (dotted, as in LeRobot; lists as a,b, [a, b] or a b; - and _ alike in",
            "undotted names; a bare --FLAG means true, --no-FLAG false):",
            *(f"  {option.ljust(width)}{text}" for option, text in rows),
        ]
    )


def _tokens(
    cls: type, argv: list[str], prog: str, positional: Sequence[str]
) -> list[tuple[str, str]]:
    """``(dotted key, value)`` pairs of ``argv``, positionals named, ``-`` read as ``_``; the
    bare tokens after a top-level list option are its items (``--tasks ball block``)."""
    hints = typing.get_type_hints(cls)
    flags = {f.name for f in dataclasses.fields(cls) if hints[f.name] is bool}
    lists = {f.name for f in dataclasses.fields(cls) if _is_list(hints[f.name])}
    slots, pairs, i = list(positional), [], 0
    while i < len(argv):
        token = argv[i]
        if not token.startswith("--") or token == "--":
            if not slots:
                raise ValueError(
                    f"unexpected argument {token!r}; options are --KEY VALUE (see {prog} --help)"
                )
            pairs.append((slots.pop(0), token))
            i += 1
            continue
        key, eq, value = token[2:].partition("=")
        if "." not in key:  # argparse-style names; a dotted key may hold a user's NAME
            key = key.replace("-", "_")
        if not eq:
            has_value = i + 1 < len(argv) and not argv[i + 1].startswith("--")
            if key.startswith("no_") and key[3:] in flags and not has_value:
                key, value = key[3:], "false"
            elif key in lists and has_value:
                end = i + 1
                while end < len(argv) and not argv[end].startswith("--"):
                    end += 1
                value, i = ",".join(argv[i + 1 : end]), end - 1
            else:
                value = argv[i + 1] if has_value else "true"
                i += has_value
        pairs.append((key, value))
        i += 1
    return pairs


def _is_list(hint: object) -> bool:
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return typing.get_origin(hint) is list or any(typing.get_origin(a) is list for a in args)


def parse_args[Config](
    cls: type[Config],
    argv: Sequence[str],
    prog: str,
    description: str,
    positional: Sequence[str] = (),
    options_file: bool = True,
) -> Config:
    """Builds config ``cls`` from ``argv``.

    ``--config FILE`` (JSON or YAML) is read first, whatever its position; then every
    ``--a.b VALUE`` / ``--a.b=VALUE`` overrides it (a bare ``--flag`` means ``true`` and
    ``--no-flag`` ``false`` for a boolean field; ``-`` and ``_`` are the same in a name). A
    ``--model.name`` that names another model than the file's drops the file's model fields
    (they belong to that other model's config class).

    Args:
        cls: a config dataclass (those of :mod:`torch_it2pf.training.config` and the console
            scripts' own, e.g. ``cli/export.py``'s).
        argv: the arguments after the program name.
        prog, description: for ``--help``.
        positional: fields set, in order, by the bare arguments.
        options_file: ``--config FILE`` is a file of options; False: ``config`` is a field of
            ``cls`` like any other (the assistance studies name their experiment file so).

    Returns:
        The validated config instance.

    Raises:
        ValueError: on a stray argument, an unknown option, a bad value or an invalid config.
        SystemExit: with status 0 after printing ``--help``.
    """
    argv = list(argv)
    if "-h" in argv or "--help" in argv:
        print(_help(cls, prog, description, positional, options_file))
        raise SystemExit(0)
    pairs = _tokens(cls, argv, prog, positional)
    data: dict = {}
    file_key = "config" if options_file else None
    for key, value in pairs:
        if key == file_key:
            data = merge_configs(data, load_config_file(value))
    model = data.get("model")
    names = [value for key, value in pairs if key == "model.name"]
    if isinstance(model, dict) and names and names[-1] != model.get("name", names[-1]):
        data["model"] = {}
    for key, value in pairs:
        if key != file_key:
            node = data
            *parents, leaf = key.split(".")
            for part in parents:
                node = node.setdefault(part, {})
                if not isinstance(node, dict):
                    raise ValueError(f"--{key}: {part} is not a section")
            node[leaf] = value
    return typing.cast(Config, build_config(cls, data))


def run_cli(main: Callable[[], int]) -> int:
    """Runs ``main``; a ``ValueError`` or ``OSError`` becomes one ``error: ...`` line on stderr
    and exit status 2 (no traceback)."""
    try:
        return main()
    except (ValueError, OSError) as err:
        print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2


def run_options_cli[Options](
    cls: type[Options],
    argv: Sequence[str] | None,
    prog: str,
    description: str,
    run: Callable[[Options, list[str]], object],
    positional: Sequence[str] = (),
    options_file: bool = True,
) -> int:
    """The ``main`` of a ``python -m`` entry point: parse ``argv`` (default ``sys.argv[1:]``)
    into ``cls`` (:func:`parse_args`), call ``run(options, argv)``; errors as :func:`run_cli`."""
    args = sys.argv[1:] if argv is None else list(argv)

    def main() -> int:
        run(parse_args(cls, args, prog, description, positional, options_file), args)
        return 0

    return run_cli(main)


def run_recipe_cli[Options: RecipeOptions](
    cls: type[Options],
    argv: Sequence[str] | None,
    prog: str,
    description: str,
    study: Callable[[Options], object],
) -> int:
    """:func:`run_options_cli` of a recipe study, the recipe being the bare argument."""
    return run_options_cli(
        cls, argv, prog, description, lambda options, _: study(options), ("recipe",)
    )

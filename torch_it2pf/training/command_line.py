"""Command lines of the console scripts: ``--config FILE`` plus dotted ``--a.b VALUE`` options.

:func:`parse_args` turns ``argv`` into a config dataclass (:mod:`torch_it2pf.training.overrides`
does the typing and validation), ``-h``/``--help`` lists every option with its type and default,
and :func:`run_cli` turns any ``ValueError`` or ``OSError`` into one ``error: ...`` line on stderr
and exit status 2, so a user sees the message, not a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from torch_it2pf.training.overrides import (
    build_config,
    load_config_file,
    merge_configs,
    option_rows,
)

__all__ = ["parse_args", "run_cli"]


def _help(cls: type, prog: str, description: str) -> str:
    rows = [
        ("--config FILE", "JSON or YAML file of options; later options override it"),
        *option_rows(cls),
    ]
    width = max(len(option) for option, _ in rows) + 2
    return "\n".join(
        [
            f"usage: {prog} [--config FILE] [--OPTION VALUE ...]",
            "",
            description,
            "",
            "options (dotted, as in LeRobot; lists as a,b or [a, b]):",
            *(f"  {option.ljust(width)}{text}" for option, text in rows),
        ]
    )


def parse_args(cls: type, argv: Sequence[str], prog: str, description: str) -> object:
    """Builds config ``cls`` from ``argv``.

    ``--config FILE`` (JSON or YAML) is read first, whatever its position; then every
    ``--a.b VALUE`` / ``--a.b=VALUE`` overrides it (a bare ``--flag`` means ``true``). A
    ``--model.name`` that names another model than the file's drops the file's model fields
    (they belong to that other model's config class).

    Args:
        cls: a config dataclass of :mod:`torch_it2pf.training.config`.
        argv: the arguments after the program name.
        prog, description: for ``--help``.

    Returns:
        The validated config instance.

    Raises:
        ValueError: on a stray argument, an unknown option, a bad value or an invalid config.
        SystemExit: with status 0 after printing ``--help``.
    """
    argv = list(argv)
    if "-h" in argv or "--help" in argv:
        print(_help(cls, prog, description))
        raise SystemExit(0)
    data: dict = {}
    pairs = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if not token.startswith("--") or token == "--":
            raise ValueError(
                f"unexpected argument {token!r}; options are --KEY VALUE (see {prog} --help)"
            )
        key, eq, value = token[2:].partition("=")
        if not eq:
            has_value = i + 1 < len(argv) and not argv[i + 1].startswith("--")
            value = argv[i + 1] if has_value else "true"
            i += has_value
        pairs.append((key, value))
        i += 1
    for key, value in pairs:
        if key == "config":
            data = merge_configs(data, load_config_file(value))
    model = data.get("model")
    names = [value for key, value in pairs if key == "model.name"]
    if isinstance(model, dict) and names and names[-1] != model.get("name", names[-1]):
        data["model"] = {}
    for key, value in pairs:
        if key != "config":
            node = data
            *parents, leaf = key.split(".")
            for part in parents:
                node = node.setdefault(part, {})
                if not isinstance(node, dict):
                    raise ValueError(f"--{key}: {part} is not a section")
            node[leaf] = value
    return build_config(cls, data)


def run_cli(main: Callable[[], int]) -> int:
    """Runs ``main``; a ``ValueError`` or ``OSError`` becomes one ``error: ...`` line on stderr
    and exit status 2 (no traceback)."""
    try:
        return main()
    except (ValueError, OSError) as err:
        print(f"error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2

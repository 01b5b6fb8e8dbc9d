"""Command-line flags generated from the config dataclasses: every field a flag, its
help the field's entry in the class docstring, its default and allowed values read from
the class, so that ``python -m ddpg train --help`` documents Table 4.1 and no default is
typed twice.

Values stay strings until the config parses them (`ddpg.agents.config.with_overrides`), so a bad
value fails with the same message as in experiments.yaml or ``--set``.
"""
from __future__ import annotations

import argparse
import dataclasses
import inspect
import re

from ddpg.agents import config as config_lib

FLAG_PREFIX = "field"  # argparse dest: field:<group>:<name>


def field_docs(cls) -> dict[str, str]:
    """name -> text of the ``Attributes:`` section of a class docstring (Google style),
    continuation lines joined."""
    doc = inspect.getdoc(cls) or ""
    docs: dict[str, str] = {}
    if "Attributes:" not in doc:
        return docs
    section = doc.split("Attributes:", 1)[1].splitlines()
    current = None
    for line in section:
        entry = re.match(r"^  (\w+): (.*)$", line)
        if entry:
            current = entry.group(1)
            docs[current] = entry.group(2).strip()
        elif current and line.startswith("    "):
            docs[current] += " " + line.strip()
        elif line.strip() and not line.startswith(" "):
            break  # the next section
    return docs


def flag_name(name: str) -> str:
    return "--" + name.replace("_", "-")


def _metavar(kind) -> str:
    if kind is bool:
        return "BOOL"
    if kind is int:
        return "INT"
    if kind is float:
        return "FLOAT"
    if kind == tuple[int, ...]:
        return "N,N,..."
    return "NAME"


def _show(value) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    if isinstance(value, bool):
        return str(value).lower()
    return str(value)


def field_default(cls, name: str):
    """The field's default, or None when it has none (the flag is then required)."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def add_config_flags(parser, group: str, classes: dict[str, type], choices: dict[str, tuple],
                     skip: tuple[str, ...] = (), aliases: dict[str, tuple[str, ...]] | None = None,
                     nargs: dict[str, str] | None = None) -> None:
    """One flag per field of the dataclasses `classes` (label -> class): fields that
    several classes share get one flag whose help gives each class's default. Given
    flags are collected with `given_fields`; absent ones are left to the config."""
    names: list[str] = []
    for cls in classes.values():
        names += [f.name for f in dataclasses.fields(cls) if f.name not in names + list(skip)]
    section = parser.add_argument_group(f"{group} fields (the config's defaults)")
    for name in names:
        owners = {label: cls for label, cls in classes.items()
                  if name in {f.name for f in dataclasses.fields(cls)}}
        label, cls = next(iter(owners.items()))
        kind = config_lib.type_hints(cls)[name]
        text = field_docs(cls).get(name, "")
        defaults = {lab: _show(field_default(c, name)) if field_default(c, name) is not None
                    else "none: required" for lab, c in owners.items()}
        if len(classes) > 1:
            shown = "; ".join(f"{lab}: {value}" for lab, value in defaults.items())
            only = "" if len(owners) == len(classes) else f" ({', '.join(owners)} only)"
            text += f"{only} [default {shown}]"
        else:
            text += f" [default {defaults[label]}]"
        if name in choices:
            text += f" [allowed: {', '.join(choices[name])}]"
        section.add_argument(flag_name(name), *(aliases or {}).get(name, ()),
                             dest=f"{FLAG_PREFIX}:{group}:{name}",
                             metavar="INT" if name in (nargs or {}) else _metavar(kind),
                             nargs=(nargs or {}).get(name), default=argparse.SUPPRESS,
                             help=text.replace("%", "%%"))


def given_fields(args: argparse.Namespace, group: str) -> dict[str, str]:
    """The fields of `group` given on the command line, name -> string value."""
    prefix = f"{FLAG_PREFIX}:{group}:"
    return {k[len(prefix):]: v for k, v in vars(args).items() if k.startswith(prefix)}


def check_owner(fields: dict, cls, flag_label: str = "--algorithm") -> None:
    """A flag of another algorithm's config is an error naming the flag and the fields
    this one allows."""
    allowed = [f.name for f in dataclasses.fields(cls)]
    for name in fields:
        if name not in allowed:
            raise ValueError(f"{flag_name(name)}: not a field of {cls.__name__} "
                             f"({flag_label}); allowed: {', '.join(allowed)}")

"""Settings declared once, as dataclass fields that describe themselves.

A field made with :func:`setting` carries its help, choices, command-line flags, bounds and
roles in its ``metadata``; the command line builds its options from them
(:mod:`atlatl_marl.cli.options`), :func:`check_settings` checks a config against them, and
:func:`derived` lets another config (the sweep's) take a field over with a new name or
default. :class:`SettingError` names settings as the caller knows them. Training, the sweep and
the command line all use these, so they live below all of them; nothing here imports more than
the standard library and the project's errors.
"""

from __future__ import annotations

import dataclasses
from dataclasses import MISSING, fields
from typing import Callable

from atlatl_marl.errors import UsageError


def _as_field(name: str, value=MISSING) -> str:
    return name if value is MISSING else f"{name}={value}"


class SettingError(UsageError):
    """A usage error about settings, in the caller's terms: ``str()`` names them as fields
    (``steps=1280``), :meth:`in_terms` as the caller's own names for them (the command line's
    ``--steps 1280``).

    ``describe(name)`` writes the message; ``name(field)`` or ``name(field, value)`` names a
    setting (with its value)."""

    def __init__(self, describe: Callable[[Callable], str]):
        self.describe = describe
        super().__init__(describe(_as_field))

    def in_terms(self, names: dict) -> str:
        """The message with each setting named by ``names`` (field -> name, e.g. its flag)."""
        def name(field: str, value=MISSING) -> str:
            shown = names.get(field, field)
            return shown if value is MISSING else (f"{shown} {value}" if shown.startswith("-") else f"{shown}={value}")

        return self.describe(name)


def setting(*flags: str, default=MISSING, default_factory=MISSING, help: str | None = None,
            choices: tuple | None = None, metavar: str | None = None, parse=None, minimum: int | None = None,
            maximum: float | None = None, cli_default=MISSING, group: str | None = None, hyperparameter: bool = False,
            invocation: bool = False, preset: bool = False, sweep: bool = False, **extra):
    """A config field and its description, all of it in the field's ``metadata``.

    ``flags``: its command-line option strings (none: not on the command line). ``help``,
    ``choices``, ``metavar``: as for an option of Python's parser. ``parse``: turns the option's text into the value
    (raising ValueError with a one-line message); by default the field's type. ``minimum``,
    ``maximum``: the smallest and largest values allowed (checked by :func:`check_settings` and
    on the command line); a maximum keeps a number that reaches memory or time bounded.
    ``cli_default``: the option's default where it is not the field's. ``group``: fields of one
    group are mutually exclusive options, and take their defaults when none is given; the group
    ``"scenario"`` (fields ``size`` and ``scenario``) is the shared ``--size L | --scenario FILE``.
    A boolean field is a switch (``--no-x`` for one that defaults to True). ``hyperparameter``:
    listed among the run's hyperparameters. ``invocation``: a setting of this invocation, not of
    the run (``--resume`` takes it from the command line, not from the saved run). ``preset``:
    left out (None), the value its config's preset gives; the field's type is the value's after
    that. ``choices`` may be a function of no arguments that gives them, for choices that a
    registry holds (names registered after the field is declared count too). ``sweep``: ``atlatl sweep`` takes it too, and passes it on to every training cell.
    """
    if preset:
        default = None
    meta = {"flags": tuple(flags), "help": help, "choices": choices, "metavar": metavar, "parse": parse,
            "minimum": minimum, "maximum": maximum, "group": group, "hyperparameter": hyperparameter, "invocation": invocation,
            "preset": preset, "sweep": sweep, **extra}
    if cli_default is not MISSING:
        meta["cli_default"] = cli_default
    return dataclasses.field(default=default, default_factory=default_factory, metadata=meta)


def field_default(cls, name: str):
    """The default value of ``cls``'s field ``name`` (MISSING when it has none)."""
    f = {f.name: f for f in fields(cls)}[name]
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def derived(cls, name: str, *flags: str, **overrides):
    """A field of another config that is ``cls``'s field ``name``: the same description
    (flags, choices, bounds, help, default), with ``overrides`` and ``flags`` replacing parts.
    Its metadata names the source field (``"source_field"``). For a setting the other config
    renames or gives another default; one it takes as it is needs only ``sweep=True`` here."""
    source = {f.name: f for f in fields(cls)}[name]
    meta = dict(source.metadata)
    if flags:
        meta["flags"] = tuple(flags)
    default = overrides.pop("default", MISSING)
    if default is MISSING:
        default = field_default(cls, name)
    else:
        meta["preset"] = False  # a default of its own, not the preset's
    unknown = set(overrides) - set(meta) - {"cli_default"}
    if unknown:
        raise TypeError(f"unknown setting description(s) {sorted(unknown)}")
    meta.update(overrides, source_field=name, sweep=False)
    return dataclasses.field(default=default, metadata=meta)


def choices_of(meta) -> tuple | None:
    """A field's choices (its metadata's ``choices``, called if it is a function)."""
    choices = meta.get("choices")
    return tuple(choices()) if callable(choices) else choices


def check_settings(config) -> None:
    """SettingError unless every field of ``config`` is within its declared choices and bounds
    (None is a setting left out, to be filled elsewhere)."""
    for f in fields(config):
        value = getattr(config, f.name)
        if value is None:
            continue
        choices, minimum, maximum = choices_of(f.metadata), f.metadata.get("minimum"), f.metadata.get("maximum")
        name = f.name
        if choices is not None and value not in choices:
            raise SettingError(lambda n: f"{n(name)} must be one of {', '.join(map(str, choices))}, got {value!r}")
        if minimum is not None and value < minimum:
            raise SettingError(lambda n: f"{n(name)} must be at least {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise SettingError(lambda n: f"{n(name)} must be at most {maximum}, got {value}")




__all__ = ["SettingError", "check_settings", "choices_of", "derived", "field_default", "setting"]

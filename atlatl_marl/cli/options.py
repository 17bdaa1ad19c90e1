"""Option helpers shared by the subcommands: positive integers, the ``--size L | --scenario
FILE`` group, and the builder of options from a config dataclass.

A config field describes its option in its metadata (see :func:`atlatl_marl.settings.setting`):
:func:`add_config_options` turns every such field into an argparse option whose ``dest`` is the
field's name, and :func:`config_kwargs` turns the parsed options back into the dataclass's
keyword arguments, the same way for every config (no per-field mapping).
"""

from __future__ import annotations

import argparse
import typing
import types
from dataclasses import MISSING, fields

from atlatl_marl.files import shown


def add_command(subparsers, name: str, func, help: str, description: str) -> argparse.ArgumentParser:
    """A subcommand's parser, with the shared ``--help`` layout; ``func(args)`` runs it and
    returns the exit status."""
    from atlatl_marl.cli.help_format import DefaultsHelpFormatter

    parser = subparsers.add_parser(name, help=help, description=description, formatter_class=DefaultsHelpFormatter)
    parser.set_defaults(func=func)
    return parser


def within(kind, minimum=None, maximum=None):
    """An argparse type: a number of ``kind`` (int or float), finite, within the bounds given."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:  # argparse would echo the text whole (a 5,000-digit seed filled the screen)
            raise argparse.ArgumentTypeError(f"invalid {kind.__name__} value: {shown(text)}") from None
        if value != value or value in (float("inf"), float("-inf")):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {shown(value)}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be at most {_bound_text(maximum)}, got {shown(value)}")
        return value

    parse.__name__ = kind.__name__  # argparse's "invalid int value: ..." for what is not a number
    return parse


def _bound_text(bound) -> str:
    """The bound as written, or ``2**256 - 1`` for one too long to read as digits."""
    if isinstance(bound, int) and bound >= 2**64 and (bound + 1) & bound == 0:
        return f"2**{bound.bit_length()} - 1"
    return str(bound)


def at_least(minimum: int):
    """An argparse type: an integer, at least ``minimum``."""
    return within(int, minimum)


positive_int = at_least(1)


def board_size(text: str) -> int:
    value = int(text)
    if value < 3:
        raise argparse.ArgumentTypeError(f"the generator needs L >= 3, got {value}")
    return value


board_size.__name__ = "int"


def add_scenario_group(parser: argparse.ArgumentParser, required: bool = True,
                       size_help: str = "play the paper's generated L x L scenarios (a fresh one each game)",
                       scenario_help: str = "play one Atlatl .scn scenario file"):
    """``--size L`` (the paper's generated boards) or ``--scenario FILE`` (an Atlatl .scn), one of
    them (``required``) or at most one; they set ``args.size`` and ``args.scenario``."""
    group = parser.add_mutually_exclusive_group(required=required)
    group.add_argument("--size", "-L", type=board_size, metavar="L", help=size_help)
    group.add_argument("--scenario", metavar="FILE", help=scenario_help)
    return group


def scenario_source(args):
    """The :class:`~atlatl_marl.engine.source.ScenarioSource` of ``--size`` / ``--scenario``."""
    from atlatl_marl.engine.source import ScenarioSource

    return ScenarioSource.of(size=args.size, scenario=args.scenario)


# --- options from a config dataclass --------------------------------------------------------------

def _on_command_line(f) -> bool:
    return bool(f.metadata.get("flags")) or f.metadata.get("group") == "scenario"


def _default(f):
    if "cli_default" in f.metadata:
        return f.metadata["cli_default"]
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return None


def _base_type(hint):
    """``int`` of ``int | None``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return args[0] if len(args) == 1 else str
    return typing.get_origin(hint) or hint


def _checked(parse):
    """``parse`` as an argparse type: its ValueError's message is the option's error."""
    def checked(text: str):
        try:
            return parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    checked.__name__ = getattr(parse, "__name__", "value")
    return checked


def _with_default(f) -> str:
    """The help of a field of a mutually exclusive group, which says its default itself (the
    option's own is None, so that the group can tell which was given)."""
    default = f.default if f.default is not MISSING else None
    return f.metadata["help"] if default is None else f"{f.metadata['help']} (default: {default})"


def shown_default(value) -> str:
    """A default as one would type it: ``3-12`` for a run of sizes, ``local,global`` for names."""
    if isinstance(value, (tuple, list)):
        if len(value) > 2 and all(isinstance(v, int) for v in value) and list(value) == list(
                range(value[0], value[0] + len(value))):
            return f"{value[0]}-{value[-1]}"
        return ",".join(map(str, value))
    return str(value)


def _preset_values(name: str) -> str:
    """``lockstep: 200000; paper: 100000``: what each preset gives the setting ``name``, with
    the boards where that changes (``search: 6, 30 at L = 4-5``)."""
    from atlatl_marl.learn.config import PRESETS, PRESETS_BY_SIDE  # the only config with presets

    def shown(preset: str, values: dict) -> str:
        ranges: list[list] = []  # [low, high, value]: adjacent ranges of one value joined
        for low, high, changes in PRESETS_BY_SIDE.get(preset, ()):
            if name in changes:
                if ranges and ranges[-1][2] == changes[name] and ranges[-1][1] + 1 == low:
                    ranges[-1][1] = high
                else:
                    ranges.append([low, high, changes[name]])
        text = f"{preset}: {shown_default(values[name])}"
        for low, high, value in ranges:
            text += f", {shown_default(value)} at L = {low if low == high else f'{low}-{high}'}"
        return text

    return "; ".join(shown(preset, values) for preset, values in PRESETS.items())


def flag_names(cls) -> dict:
    """Each setting of the dataclass ``cls`` by its command-line flag (field -> ``--flag``); a
    field derived from another config's is known by its source's name too, so that errors of
    the config it feeds (a sweep's TrainConfig) name the option that set it."""
    names = {}
    for f in fields(cls):
        flags = f.metadata.get("flags") or (("--" + f.name,) if f.metadata.get("group") == "scenario" else ())
        if flags:
            flag = next((x for x in flags if x.startswith("--")), flags[0])
            names[f.name] = flag
            names.setdefault(f.metadata.get("source_field", f.name), flag)
    return names


def add_config_options(parser: argparse.ArgumentParser, cls, groups: dict | None = None) -> None:
    """An option for every field of the dataclass ``cls`` that declares one, in field order.

    A setting its preset gives lists every preset's value; other defaults are shown as one
    would type them (:func:`shown_default`). ``groups``: ``{field: title}``, the fields whose
    options ``--help`` lists under a heading of their own (an algorithm's settings)."""
    from atlatl_marl.settings import choices_of

    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in fields(cls)}
    titled: dict[str, argparse._ArgumentGroup] = {}
    groups_of = groups or {}
    groups: dict[str, argparse._MutuallyExclusiveGroup] = {}
    for f in fields(cls):
        if not _on_command_line(f):
            continue
        meta = f.metadata
        group = meta.get("group")
        if group == "scenario":
            if "scenario" not in groups:
                groups["scenario"] = add_scenario_group(parser, required=False,
                                                        size_help=_with_default(by_name["size"]),
                                                        scenario_help=_with_default(by_name["scenario"]))
            continue
        target = parser
        if f.name in groups_of:
            title = groups_of[f.name]
            target = titled.get(title) or titled.setdefault(title, parser.add_argument_group(title))
        if group is not None:
            target = groups.get(group) or groups.setdefault(group, parser.add_mutually_exclusive_group())
        flags = meta["flags"]
        default = None if group is not None else _default(f)
        help_text = _with_default(f) if group is not None else meta.get("help")
        if meta.get("preset"):
            help_text = f"{help_text} (default: {_preset_values(meta.get('source_field', f.name))})"
        elif isinstance(default, (tuple, list)):
            help_text = f"{help_text} (default: {shown_default(default)})"
        base = _base_type(hints[f.name])
        if base is bool:
            target.add_argument(*flags, dest=f.name, action="store_false" if default else "store_true",
                                default=default, help=help_text)
            continue
        kw = {"dest": f.name, "default": default, "help": help_text}
        choices = choices_of(meta)
        if choices is not None:
            kw["choices"] = choices
        if meta.get("metavar") or choices is None:
            long_flag = next((s for s in flags if s.startswith("--")), flags[0])
            kw["metavar"] = meta.get("metavar") or long_flag.lstrip("-").upper().replace("-", "_")
        if meta.get("parse") is not None:
            kw["type"] = _checked(meta["parse"])
        elif base in (int, float) and (meta.get("minimum") is not None or meta.get("maximum") is not None):
            kw["type"] = within(base, meta.get("minimum"), meta.get("maximum"))
        elif base in (int, float):
            kw["type"] = base
        target.add_argument(*flags, **kw)


def config_kwargs(args: argparse.Namespace, cls, invocation_only: bool = False) -> dict:
    """The keyword arguments of ``cls`` that the parsed ``args`` give (those of
    :func:`add_config_options`). Of a mutually exclusive group, none is set when none was given
    (each keeps its default). ``invocation_only``: only the fields marked ``invocation``."""
    kwargs, groups = {}, {}
    for f in fields(cls):
        if not _on_command_line(f) or (invocation_only and not f.metadata.get("invocation")):
            continue
        value = getattr(args, f.name)
        group = f.metadata.get("group")
        if group is None:
            kwargs[f.name] = value
        else:
            groups.setdefault(group, {})[f.name] = value
    for members in groups.values():
        if any(v is not None for v in members.values()):
            kwargs.update(members)
    return kwargs

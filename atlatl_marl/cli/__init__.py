"""The ``atlatl`` command line: the only layer that parses options.

Each subcommand lives in its own module, which provides ``HELP`` (one line), ``DESCRIPTION``,
``add_options(parser)`` and ``run(args)`` (returning the exit status), and keeps heavy imports
(torch, matplotlib) inside ``run``, so ``atlatl pit`` starts quickly. A user's error is an
:class:`atlatl_marl.errors.AtlatlError`, raised anywhere: :func:`main` prints its one line and
exits with status 2; anything else keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from contextlib import contextmanager

from atlatl_marl import __version__
from atlatl_marl.cli.options import add_command
from atlatl_marl.errors import AtlatlError

#: The subcommands and their modules, in the order ``--help`` lists them.
SUBCOMMANDS = {
    "pit": "atlatl_marl.cli.pit",
    "replay": "atlatl_marl.cli.replay",
    "train": "atlatl_marl.cli.train",
    "sweep": "atlatl_marl.cli.sweep",
    "play": "atlatl_marl.cli.play",
    "league": "atlatl_marl.cli.league",
    "policies": "atlatl_marl.cli.policies",
    "models": "atlatl_marl.cli.models",
}


#: The optional dependencies by the top-level module a command may miss, and the extra that
#: installs each (see pyproject.toml).
EXTRAS = {"torch": "learn", "stable_baselines3": "learn", "sb3_contrib": "learn", "supersuit": "learn",
          "tensorboard": "learn", "matplotlib": "plot", "scipy": "plot", "ray": "ray"}


def missing_extra_message(exc: ModuleNotFoundError) -> str | None:
    """The one line for a missing optional dependency, with its install command; None for any
    other missing module (a broken install, which keeps its traceback)."""
    top = (exc.name or "").split(".")[0]
    if top not in EXTRAS:
        return None
    extra = EXTRAS[top]
    hint = "install torch >= 2.8 (a CPU build is enough) first, then " if top == "torch" else ""
    return f"this needs the '{extra}' extra ({top} is not installed): {hint}pip install 'atlatl-marl[{extra}]'"


@contextmanager
def _watching_ctrl_c():
    """Note every Ctrl-C (then raise KeyboardInterrupt as Python does), and keep the interrupts
    that land inside C callbacks, which Python can only report, off the terminal; both are
    undone on the way out."""
    seen = {"pressed": False}
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return
    previous_handler, previous_hook = signal.getsignal(signal.SIGINT), sys.unraisablehook

    def on_ctrl_c(signum, frame):
        seen["pressed"] = True
        signal.default_int_handler(signum, frame)

    def quiet_unraisable(info):
        if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
            return
        previous_hook(info)

    signal.signal(signal.SIGINT, on_ctrl_c)
    sys.unraisablehook = quiet_unraisable
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous_handler)
        sys.unraisablehook = previous_hook


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="atlatl",
        description="Atlatl hex wargame toolkit: pit policies head-to-head, train agents, replay games.")
    parser.add_argument("--version", action="version", version=f"atlatl-marl {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        module.add_options(add_command(subparsers, name, module.run, module.HELP, module.DESCRIPTION))
    return parser


#: How long the first run's compile takes, as measured on a cold cache (`atlatl pit` on a shared
#: 2-core machine: 25-31 s of CPU time, 28-57 s of wall time as the load went from 1.3 to 2).
COMPILE_TIME = "about 30 s, more on a busy machine"


def main(argv=None) -> int:
    from atlatl_marl.kernel_cache import use_source_keyed_cache

    use_source_keyed_cache()  # before the subcommands' imports define the kernels
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    from atlatl_marl.engine.compile import cache_is_cold

    if cache_is_cold():
        print(f"atlatl {args.command}: compiling the game's rules for this machine, once ({COMPILE_TIME})...",
              file=sys.stderr, flush=True)
    with _watching_ctrl_c() as ctrl_c:
        return _run(args, ctrl_c)


#: The longest error line the command line prints: a message quoting a 1 MB name is cut here.
MAX_ERROR_CHARS = 1000


def one_line(message: str) -> str:
    """``message`` as one printable line of at most MAX_ERROR_CHARS characters: a path holding
    a newline cannot split it, and a huge name is not repeated in full."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message[:4 * MAX_ERROR_CHARS])
    return text if len(text) <= MAX_ERROR_CHARS else text[:MAX_ERROR_CHARS - 3] + "..."


def _in_command_terms(exc: AtlatlError, command: str) -> str:
    """The error's message, naming settings by this command's flags where it names them at all
    (a subcommand module's ``CONFIG`` is the config class its options come from)."""
    config = getattr(importlib.import_module(SUBCOMMANDS[command]), "CONFIG", None)
    if config is None or not hasattr(exc, "in_terms"):
        return str(exc)
    from atlatl_marl.cli.options import flag_names

    return exc.in_terms(flag_names(config))


def _run(args, ctrl_c: dict) -> int:
    try:
        return int(args.func(args) or 0)
    except AtlatlError as exc:
        print(f"atlatl {args.command}: error: {one_line(_in_command_terms(exc, args.command))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"atlatl {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (``atlatl pit ... | head``): stop quietly
        sys.stdout = None
        return 141
    except ModuleNotFoundError as exc:
        message = missing_extra_message(exc)
        if message is None:
            raise
        print(f"atlatl {args.command}: error: {message}", file=sys.stderr)
        return 2
    except Exception:
        if not ctrl_c["pressed"]:
            raise
        # a library turned the interrupt into an error of its own (numba does while compiling)
        print(f"atlatl {args.command}: interrupted", file=sys.stderr)
        return 130

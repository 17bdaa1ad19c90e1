"""The ``--help`` layout shared by every ``atlatl`` command."""

from __future__ import annotations

import argparse


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except the uninformative ones: ``None`` (the help says what
    happens then), ``False`` and those of switches (``--no-progress``: an on or off switch), and
    lists (their help shows them as one would type them)."""

    def _get_help_string(self, action):
        if (action.default is None or action.default is False or action.nargs == 0
                or isinstance(action.default, (tuple, list))):
            return action.help
        return super()._get_help_string(action)

"""Recorded games, the browser viewer, and logs of the Atlatl engine.

* :mod:`.record`: the game-record format (build, save, load, check, replay) and ``ReplayError``;
* :mod:`.recording`: playing games with policies to record them (``record_game``, pit runs);
* :mod:`.viewer`: the self-contained HTML viewer, its text lines and ``rgb_array`` frames;
* :mod:`.atlatl_log`: games logged by the Atlatl engine's server, checked and turned into records.

The ``atlatl replay`` command is in the command-line package (``cli/replay.py``); nothing here
imports it.
"""

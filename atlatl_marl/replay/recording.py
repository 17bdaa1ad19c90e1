"""Recording games: play them with policies and keep each as a record (:mod:`.record`)."""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

from atlatl_marl.engine import Game
from atlatl_marl.engine.scenario import Scenario
from atlatl_marl.play import play_game, start_game
from atlatl_marl.replay.record import record_from_events, save_record
from policies import make_policy

#: File name of game ``index`` in a folder of recorded games.
GAME_FILE = "game-{index:06d}.json"
_GAME_NAME = re.compile(r"game-[0-9]{6,}\.json")


def record_game(scenario: Scenario | Game, blue, red, blue_seed=None, red_seed=None,
                num_actions: int | None = None, info: dict | None = None) -> dict:
    """Play one game and return its record.

    ``blue`` and ``red`` are policies (objects with ``reset``/``act``) or policy names;
    each is reset with its seed (a name is built with it).
    """
    game = scenario if isinstance(scenario, Game) else Game(scenario, num_actions=num_actions)
    players, names = [], {}
    for faction, policy, seed in (("blue", blue, blue_seed), ("red", red, red_seed)):
        if isinstance(policy, str):
            names[faction] = policy
            policy = make_policy(policy, seed=seed)
        else:
            names[faction] = getattr(policy, "name", type(policy).__name__)
        policy.reset(seed)
        players.append(policy)
    result = play_game(game.new_initial_state(), players[0], players[1], record=True)
    return record_from_events(game, result.events, players=names, info=info)


def game_files(directory: str | os.PathLike) -> list[Path]:
    """The game records (``game-NNNNNN.json``) already in ``directory``, in name order."""
    folder = Path(directory)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if _GAME_NAME.fullmatch(p.name))


def refuse_used_folder(directory: str | os.PathLike) -> None:
    """FileExistsError when ``directory`` already holds game records (see :func:`record_pit_games`)."""
    old = game_files(directory)
    if old:
        raise FileExistsError(f"{directory} already holds {len(old)} game record(s)")


def record_pit_games(directory: str | os.PathLike, blue: str, red: str, source, games: int,
                     seed: int = 0, overwrite: bool = False) -> list[Path]:
    """Record games ``0..games-1`` of the pit run ``pit(blue, red, source, games, seed)``.

    Game ``i`` uses the pit's seeds (:func:`atlatl_marl.play.start_game`), so its record
    replays to the score that run reports for game ``i``. Files are ``game-000000.json``, ...
    in ``directory`` (created if missing). A folder that already holds game records is refused
    (FileExistsError) unless ``overwrite``, which first removes them, so that no game of an
    earlier run is left beside the new ones. Returns the paths in game order.
    """
    out = Path(directory)
    if not overwrite:
        refuse_used_folder(out)
    for path in game_files(out):
        path.unlink()
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(int(games)):
        game, rng = start_game(source, seed, i)
        record = record_game(game, blue, red, rng, rng,
                             info={"seed": int(seed), "game": i, "source": source.describe()})
        path = out / GAME_FILE.format(index=i)
        save_record(record, path)
        paths.append(path)
    return paths


#: Room asked for beyond the estimate of the records' size (games differ in length).
ROOM_MARGIN = 1.5


def check_room(directory: str | os.PathLike, blue: str, red: str, source, games: int, seed: int = 0) -> None:
    """OSError (one line) unless ``directory`` (made if missing) can be written and has room for
    about ``games`` records like game 0's, with a margin of :data:`ROOM_MARGIN`; checked before
    any game is played, so a small disk is found at once, not after every game was played."""
    import tempfile

    from atlatl_marl.replay.record import dumps_record

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    handle, probe = tempfile.mkstemp(prefix=".atlatl-write-check-", dir=out)
    os.close(handle)
    os.unlink(probe)
    game, rng = start_game(source, seed, 0)
    one = len(dumps_record(record_game(game, blue, red, rng, rng,
                                       info={"seed": int(seed), "game": 0, "source": source.describe()})))
    need = int(one * int(games) * ROOM_MARGIN)
    stats = os.statvfs(out)
    free = stats.f_bavail * stats.f_frsize
    if need > free:
        raise OSError(errno.ENOSPC, f"{games} records need about {need / 1e6:.1f} MB there, "
                                    f"{free / 1e6:.1f} MB are free")


__all__ = ["GAME_FILE", "check_room", "game_files", "record_game", "record_pit_games", "refuse_used_folder"]

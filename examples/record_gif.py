"""Record one game and write it as an animated GIF (the replay viewer's picture, frame by frame).

    python examples/record_gif.py --size 5 --blue pass-agg --red random -o game.gif
    python examples/record_gif.py --scenario mobile-defense.scn -o game.gif --record game.json
    python examples/record_gif.py --from-record game.json -o game.gif

Each frame is ``render.rgb_array`` of one step (what ``render_mode="rgb_array"`` returns),
with the last decision's fire or move line. ``--record`` also saves the game as JSON, for
``atlatl replay game.json -o game.html``.
"""

from __future__ import annotations

import argparse
import sys

from atlatl_marl.engine.scenario import load_scenario
from atlatl_marl.play import ScenarioSource, start_game
from atlatl_marl.replay.record import load_record, save_record
from atlatl_marl.replay.recording import record_game
from atlatl_marl.replay.viewer import frames_rgb

#: Milliseconds each frame shows, and the last one (so the end can be read).
FRAME_MS = 300
LAST_FRAME_MS = 2000


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--size", "-L", type=int, default=5, help="the paper's generated L x L board")
    where.add_argument("--scenario", help="an Atlatl .scn file")
    where.add_argument("--from-record", metavar="JSON", help="draw a recorded game instead of playing one")
    parser.add_argument("--blue", default="pass-agg")
    parser.add_argument("--red", default="random")
    parser.add_argument("--seed", type=int, default=0, help="seeds the board and both policies")
    parser.add_argument("-o", "--output", default="game.gif")
    parser.add_argument("--record", metavar="JSON", help="also save the game record here")
    args = parser.parse_args(argv)

    if args.from_record:
        record = load_record(args.from_record)
    else:
        source = ScenarioSource(scenario=load_scenario(args.scenario)) if args.scenario else ScenarioSource(size=args.size)
        game, rng = start_game(source, args.seed, 0)
        record = record_game(game, args.blue, args.red, rng, rng, info={"seed": args.seed})
    if args.record:
        save_record(record, args.record)
        print(f"wrote {args.record}: the game's record, {len(record['decisions'])} decisions "
              f"(atlatl replay {args.record} -o game.html draws it as a page)")

    from PIL import Image

    frames = [Image.fromarray(picture) for picture in frames_rgb(record)]
    durations = [FRAME_MS] * (len(frames) - 1) + [LAST_FRAME_MS]
    frames[0].save(args.output, save_all=True, append_images=frames[1:], duration=durations, loop=0,
                   optimize=False, disposal=1)
    print(f"wrote {args.output}: an animated GIF of {len(frames)} frames, {record['players']['blue']} (blue) against "
          f"{record['players']['red']} (red), final score {record['final']['score']:+.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Draw one state's board beside the 18 channels of its global and local observations.

Like the paper's Figures 3 and 5: the board (the inner 5 x 5 of the local window shaded), then
each channel of the global observation on the board's hexes, then each channel of the local
observation on the 7 x 7 window, drawn as the hex board it is (tensor column 0 an even column,
odd columns half a hex lower), with the 24 perimeter cells outlined.

    python examples/draw_observations.py --out docs/observations.png
    python examples/draw_observations.py --size 12 --seed 3 --moves 10 --out board.png
    python examples/draw_observations.py --scenario path/to/file.scn --out file.png

Needs matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from atlatl_marl import observations as obs
from atlatl_marl.engine import rules
from atlatl_marl.engine.game import Game
from atlatl_marl.engine.scenario import Scenario, UnitSpec, generate, load_scenario, paper_scoring

TERRAIN_COLOURS = {"clear": "#d6e6b2", "water": "#6096d6", "rough": "#b08c60", "marsh": "#96bea0",
                   "urban": "#a0a0a0", "unused": "#282828"}
FACTION_COLOURS = ("#2858dc", "#d22828")
PANEL_COLUMNS = 6  # channels per row of small panels
SQRT3 = math.sqrt(3.0)


def figure5_board() -> Scenario:
    """A 10 x 10 clear board with one city, 3 blue and 4 red infantry (as in the paper's Figure 5)."""
    size = 10
    terrain = [rules.CLEAR] * (size * size)
    terrain[4 * size + 6] = rules.URBAN
    placed = [(rules.BLUE, 3, 5), (rules.BLUE, 1, 2), (rules.BLUE, 2, 8),
              (rules.RED, 7, 1), (rules.RED, 8, 4), (rules.RED, 6, 8), (rules.RED, 9, 9)]
    units = tuple(UnitSpec(rules.INFANTRY, f, rules.FULL_STRENGTH, row * size + col, f"{rules.FACTIONS[f]} {k}")
                  for k, (f, col, row) in enumerate(placed))
    max_phases, city_score, loss_penalty = paper_scoring(size)
    return Scenario(size, size, tuple(terrain), units, max_phases=max_phases, city_score=city_score,
                    loss_penalty=loss_penalty, name="figure-5 board")


def hex_polygons(width: int, height: int, radius: float = 1.0) -> np.ndarray:
    """Corners of flat-topped hexes, ``(width * height, 6, 2)``, row 0 at the top."""
    index = np.arange(width * height)
    col, row = index % width, index // width
    cx = 1.5 * radius * col
    cy = -SQRT3 * radius * (row + 0.5 * (col % 2))
    angles = np.radians(60.0 * np.arange(6))
    return np.stack([cx[:, None] + radius * np.cos(angles), cy[:, None] + radius * np.sin(angles)], axis=-1)


def draw_hexes(ax, polygons, values=None, colours=None, cmap="viridis", vmin=0.0, vmax=1.0, edges=None):
    from matplotlib.collections import PolyCollection

    collection = PolyCollection(polygons, edgecolors=edges if edges is not None else "#666666", linewidths=0.4)
    if values is not None:
        collection.set_array(np.asarray(values, dtype=float))
        collection.set_cmap(cmap)
        collection.set_clim(vmin, vmax)
    else:
        collection.set_facecolors(colours)
    ax.add_collection(collection)
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.axis("off")
    return collection


def channel_range(ch: int):
    if ch == obs.CH_SCORE:
        return "RdBu", -1.0, 1.0
    return "viridis", 0.0, 1.0


def draw_board(ax, state, frame):
    game = state.game
    polygons = hex_polygons(game.width, game.height)
    colours = [TERRAIN_COLOURS[rules.TERRAINS[t]] for t in game.terrain]
    edges = ["#1040c0" if frame.cell[h] >= 0 else "#666666" for h in range(game.grid.size)]
    draw_hexes(ax, polygons, colours=colours, edges=edges)
    inner = polygons[frame.cell >= 0]
    from matplotlib.collections import PolyCollection
    ax.add_collection(PolyCollection(inner, facecolors="#1040c022", edgecolors="#1040c0", linewidths=1.2))
    centres = polygons.mean(axis=1)
    for u in np.flatnonzero(state.unit_alive):
        x, y = centres[state.unit_hex[u]]
        ring = "gold" if u == state.unit_on_move else "white"
        ax.plot(x, y, "o", ms=13, mfc=FACTION_COLOURS[game.unit_faction[u]], mec=ring, mew=2.5)
        ax.text(x, y, f"{state.unit_strength[u]:.0f}", ha="center", va="center", fontsize=6, color="white")
    for h in game.city_hexes:
        x, y = centres[h]
        owner = state.city_owner[h]
        ax.plot(x, y + 0.55, "s", ms=5, color="#ffffff" if owner == rules.NEUTRAL else FACTION_COLOURS[owner])
    on_move = "game over" if state.is_terminal() else f"{rules.FACTIONS[state.faction_on_move]} on move (gold ring)"
    ax.set_title(f"{game.scenario.name or 'board'}: {game.width} x {game.height}, {on_move}\n"
                 "shaded: the inner 5 x 5 of the local window", fontsize=9)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    key = [Line2D([], [], ls="", marker="o", ms=9, mfc=FACTION_COLOURS[f], mec="white", mew=2,
                  label=f"{rules.FACTIONS[f]} unit (its strength)") for f in (rules.BLUE, rules.RED)]
    key += [Line2D([], [], ls="", marker="o", ms=9, mfc="#888888", mec="gold", mew=2.5, label="the unit on move"),
            Line2D([], [], ls="", marker="s", ms=5, color="#ffffff", mec="#666666", label="city (neutral; else its owner's colour)")]
    present = sorted({rules.TERRAINS[t] for t in game.terrain})
    key += [Patch(facecolor=TERRAIN_COLOURS[t], edgecolor="#666666", label=t) for t in present]
    ax.legend(handles=key, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2, fontsize=7, frameon=False)


def draw_channels(fig, spec, planes, width, height, title, perimeter=None):
    """18 small hex maps in a 3 x 6 block of ``spec``, with a colour bar for each of the two scales."""
    block = spec.subgridspec(math.ceil(obs.NUM_CHANNELS / PANEL_COLUMNS), PANEL_COLUMNS, hspace=0.35, wspace=0.05)
    polygons = hex_polygons(width, height)
    edges = None
    if perimeter is not None:
        edges = ["#ff8c00" if perimeter[h] else "#666666" for h in range(width * height)]
    axes, scales = [], {}
    for ch in range(obs.NUM_CHANNELS):
        ax = fig.add_subplot(block[ch // PANEL_COLUMNS, ch % PANEL_COLUMNS])
        axes.append(ax)
        cmap, vmin, vmax = channel_range(ch)
        scales[cmap] = draw_hexes(ax, polygons, values=planes[ch].ravel(), cmap=cmap, vmin=vmin, vmax=vmax, edges=edges)
        ax.set_title(f"{ch} {obs.CHANNEL_NAMES[ch]}", fontsize=7)
        if ch == 0:
            ax.text(0.0, 1.3, title, transform=ax.transAxes, fontsize=10, fontweight="bold", va="bottom")
    # the 0..1 scale under the left half of the block, the score's beside it at the same height
    bar = fig.colorbar(scales["viridis"], ax=axes, orientation="horizontal", fraction=0.04, pad=0.04, aspect=40,
                       shrink=0.45, anchor=(0.0, 1.0))
    left = bar.ax.get_position()
    right = axes[-1].get_position().x1
    score_bar = fig.colorbar(scales["RdBu"], orientation="horizontal",
                             cax=fig.add_axes([right - left.width, left.y0, left.width, left.height]))
    bar.set_label(f"channels 0-{obs.CH_SCORE - 1}", fontsize=7)
    score_bar.set_label(f"channel {obs.CH_SCORE}: own score / {obs.SCORE_SCALE:.0f} (shown clipped to -1..1)", fontsize=7)
    for b in (bar, score_bar):
        b.ax.tick_params(labelsize=6)


def draw(state, faction, out, profile=obs.PAPER_DECAY, constant_channels="paper", sectors="equal", dpi=110):
    import matplotlib.pyplot as plt

    fig = figure(state, faction, profile, constant_channels, sectors)
    if str(out).lower().endswith(".png"):
        # The figure is opaque: an RGB PNG, compressed harder, holds the same pixels in 10% less.
        fig.savefig(out, dpi=dpi, bbox_inches="tight", pil_kwargs={"optimize": True})
        from PIL import Image

        with Image.open(out) as picture:
            rgb = picture.convert("RGB") if picture.mode == "RGBA" and picture.getextrema()[3] == (255, 255) else None
        if rgb is not None:
            rgb.save(out, optimize=True)
    else:
        fig.savefig(out, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def figure(state, faction, profile=obs.PAPER_DECAY, constant_channels="paper", sectors="equal"):
    """The matplotlib figure: the board with its key, then both observations with their colour bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    game = state.game
    unit = obs.default_centre_unit(state, faction)
    centre = int(state.unit_hex[unit]) if unit >= 0 else (game.height // 2) * game.width + game.width // 2
    frame = obs.local_frame(game.width, game.height, centre, profile, sectors)
    global_obs = obs.global_observation(state, faction)
    local = obs.local_observation(state, faction, None, profile, constant_channels, sectors)
    perimeter = np.zeros(obs.LOCAL_SIZE * obs.LOCAL_SIZE, dtype=bool)
    perimeter[[r * obs.LOCAL_SIZE + c for r, c in obs.PERIMETER_CELLS]] = True

    fig = plt.figure(figsize=(22, 6.2))
    outer = fig.add_gridspec(1, 3, width_ratios=[1.0, 1.45, 1.45], wspace=0.08)
    draw_board(fig.add_subplot(outer[0]), state, frame)
    draw_channels(fig, outer[1], global_obs, game.width, game.height,
                  f"global observation, 18 x {game.height} x {game.width}\n({rules.FACTIONS[faction]}'s side)")
    draw_channels(fig, outer[2], local, obs.LOCAL_SIZE, obs.LOCAL_SIZE,
                  f"local observation, 18 x 7 x 7, perimeter outlined\n"
                  f"(decay {profile.name}, constant channels {constant_channels}, sectors {sectors})",
                  perimeter=perimeter)
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--size", type=int, help="a generated L x L board (default: the Figure-5 board)")
    source.add_argument("--scenario", help="an Atlatl .scn file")
    parser.add_argument("--seed", type=int, default=0, help="seed for the generator and the random moves")
    parser.add_argument("--moves", type=int, default=0, help="random legal decisions to play first")
    parser.add_argument("--profile", choices=sorted(obs.DECAY_PROFILES), default="paper")
    parser.add_argument("--constant-channels", choices=obs.CONSTANT_CHANNEL_RULES, default="paper")
    parser.add_argument("--sectors", choices=obs.SECTOR_RULES, default="equal")
    parser.add_argument("--out", default="observations.png")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    if args.scenario:
        scenario = load_scenario(args.scenario)
    elif args.size:
        scenario = generate(args.size, rng)
    else:
        scenario = figure5_board()
    state = Game(scenario).new_initial_state()
    for _ in range(args.moves):
        if state.is_terminal():
            break
        state.apply_action(int(rng.choice(state.legal_actions())))
    faction = state.faction_on_move
    draw(state, faction, args.out, obs.DECAY_PROFILES[args.profile], args.constant_channels, args.sectors)
    print(f"wrote {args.out}: the board ({scenario.name or 'a scenario'}, {state.game.width} x {state.game.height}) beside its global "
          f"(18 x {state.game.height} x {state.game.width}) and local (18 x {obs.LOCAL_SIZE} x {obs.LOCAL_SIZE}) "
          f"observations, from {rules.FACTIONS[faction]}'s side")


if __name__ == "__main__":
    main()

"""``atlatl models``: the committed models, the best of each level by name, and how each was made."""

from __future__ import annotations

import json

HELP = "list the committed models: the best of each level by name (model:best-L5), scores, commands"
DESCRIPTION = ("List every committed model file: its name where docs/results/best.json names it the "
               "best of a level (play it as model:best-L5), its board sizes, observation and side, "
               "its scores against Pass-Agg on stated games, and the atlatl train command that makes "
               "it again.")


def add_options(p) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON list instead of text")
    p.add_argument("--best", action="store_true", help="only the named best model of each level")


def run(args) -> int:
    from atlatl_marl.learn.zoo import committed_models

    models = committed_models()
    if args.best:
        models = [m for m in models if m["names"]]
    if args.json:
        print(json.dumps(models, allow_nan=False))
        return 0
    for m in models:
        sizes = "L = " + (f"{m['sizes'][0]}..{m['sizes'][-1]}" if len(m["sizes"]) > 1 else
                          str(m["sizes"][0]) if m["sizes"] else "?")
        title = f"{', '.join('model:' + n for n in m['names'])} = " if m["names"] else ""
        print(f"{title}model:{m['path']}")
        print(f"    {sizes}, {m['obs']} observation, plays {m['side']}, {m['algo']}")
        for e in m["evaluations"]:
            against = e["red"] if str(e["blue"]).startswith("model:") else e["blue"]
            print(f"    {e['scenario']}: {e['mean']:+.1f} +- {e['sem']:.1f} against {against}, {e['games']:,} games "
                  f"of seed {e['seed']} ({e['file']})")
        print(f"    made by: {m['command'] or '(its run.json is not kept)'}")
    return 0


__all__ = ["add_options", "run"]

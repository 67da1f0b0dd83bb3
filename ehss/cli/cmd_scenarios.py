"""ehss scenarios: the bundled scenarios, each with its kind and description.

Any of them is given to ``ehss sim``, ``ehss hil`` or ``ehss sweep`` by its name; a scenario of
your own by the path of its TOML file (docs/scenarios.md describes every key).
"""

from __future__ import annotations

import argparse
from typing import Any

from ehss.config.tables import table

from .console import ui_of


def add_parser(sub: Any) -> None:
    p = sub.add_parser("scenarios", help="list the bundled scenarios",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ehss.hil.sim.scenarios import bundled

    ui = ui_of(args)
    rows = bundled()
    ui.show(table(("scenario", "kind", "description"), rows,
                  title="bundled scenarios (ehss sim NAME; your own: a .toml path, "
                        "docs/scenarios.md)"))
    ui.emit({"command": "scenarios",
             "scenarios": [{"name": n, "kind": k, "description": d} for n, k, d in rows]})
    return 0

"""ehss config --schema | --check CONFIG: the config reference as a JSON Schema, or one config
validated and printed in full.

``--schema`` prints the JSON Schema (draft 2020-12) generated from the field metadata (every
key's type, unit, default, limits and meaning; docs/config.md is the same reference as a
page). ``--check CONFIG`` loads the config, runs its fixed-point design, reads the flow table
of a plant law ``table`` (``plant.flow_table``) and prints it as TOML
under the current key names with every default filled in (old key names are reported as
warnings on stderr); a bad config is one error line and exit code 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from ehss.config import load, to_dict

from .options import check_plant_inputs


def add_parser(sub: Any) -> None:
    p = sub.add_parser("config", help="print the config schema, or check a config",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--schema", action="store_true",
                      help="print the JSON Schema of a config file")
    what.add_argument("--check", metavar="CONFIG",
                      help="validate CONFIG (limits, cross-checks, fixed-point design) and "
                           "print it in full under the current key names")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import tomli_w

    from ehss.codegen.design import design
    from ehss.codegen.reference import json_schema

    if args.schema:
        print(json.dumps(json_schema(), indent=2))
        return 0
    cfg = load(args.check)
    design(cfg)
    check_plant_inputs(cfg)
    print(tomli_w.dumps(to_dict(cfg)), end="")
    return 0

"""Build on the host everything a run in the slow VM needs, so that the VM only runs it:
``python -m ehss.hil.rig.prebuild [CONFIG...]`` (default: the bundled paper bench). For the
``ehss`` profile: the generated C, the cffi node, the native node, the plant's C, the native
plant and the fixed-point controller; for ``cia408``: the generated C, the cffi module of the
CANopen device (:mod:`ehss.hil.rig.canopen_node`), the native CANopen node, the native PDO
plant, the plant's C and the controller."""

from __future__ import annotations

import sys

from ehss.codegen.cache import generated_dir
from ehss.config import load
from ehss.config.resources import example_config

from ..native.build import build_canopen_plant, build_native_plant
from .canopen_node import build_canopen_native_node, build_canopen_python_node
from .controller_nodes import build_native_node, build_python_node
from ..sim.plant import Plant
from ..sim.controllers import make_controller


def prebuild(config: str) -> str:
    """Build everything for ``config``; returns a one-line account of what is where."""
    cfg = load(config)
    gen = generated_dir(cfg)
    built = [str(gen)]
    if cfg.can.profile == "cia408":
        build_canopen_python_node(gen)
        built += ["the CANopen device's cffi module", str(build_canopen_native_node(gen)),
                  str(build_canopen_plant())]
    else:
        build_python_node(gen)
        built += [str(build_native_node(gen)), str(build_native_plant(gen))]
    Plant(cfg)
    make_controller(cfg, "fixed")
    return f"prebuild {config}: " + ", ".join(built)


if __name__ == "__main__":
    for name in sys.argv[1:] or [str(example_config())]:
        print(prebuild(name))

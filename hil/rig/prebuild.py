"""Build on the host everything a run in the slow VM needs (generated C, the cffi node, the native
node, the plant's C, the native plant, the fixed-point controller), so that the VM only runs it:
``python -m ehss.hil.rig.prebuild [CONFIG]`` (default: the bundled paper bench)."""

from __future__ import annotations

import sys

from ehss.codegen.cache import generated_dir
from ehss.config import load
from ehss.config.resources import example_config

from ..native.build import build_native_plant
from .controller_nodes import build_native_node, build_python_node
from ..sim.plant import Plant
from ..sim.controllers import make_controller


def prebuild(config: str) -> str:
    """Build everything for ``config``; returns a one-line account of what is where."""
    cfg = load(config)
    gen = generated_dir(cfg)
    build_python_node(gen)
    exe = build_native_node(gen)
    plant_exe = build_native_plant(gen)
    Plant(cfg)
    make_controller(cfg, "fixed")
    return f"prebuild: {gen}, {exe}, {plant_exe}"


if __name__ == "__main__":
    print(prebuild(sys.argv[1] if len(sys.argv) > 1 else str(example_config())))

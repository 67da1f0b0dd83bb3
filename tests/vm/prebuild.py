"""Build, on the host, everything the VM tier needs (generated C, cffi node, native node, the
plant's C), so the slow VM only runs it: ``python -m tests.vm.prebuild``."""

from __future__ import annotations

from codegen.config import load
from hil.node import build_native_node, build_python_node, generated_dir
from hil.plant import Plant

from tests.vm.test_vcan import CONFIG


def main() -> None:
    cfg = load(CONFIG)
    gen = generated_dir(cfg)
    build_python_node(gen)
    print(f"prebuild: {gen}, {build_native_node(gen)}")
    Plant(cfg)
    from hil.sim import make_controller
    make_controller(cfg, "fixed")


if __name__ == "__main__":
    main()

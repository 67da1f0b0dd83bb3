"""`make demo`: the main job end to end on a config (default examples/bench.toml).

1. generate the controller, CAN database and pack/unpack into build/gen;
2. verify the C against the double model over the whole envelope (the accuracy table);
3. run the paper's heavy-load sine in closed loop without CAN, compensator off and on;
4. run the same over the CAN bus (the default bus) with the plant as its own node.
"""

from __future__ import annotations

import sys
import time

from .config import load
from .design import design
from .errors import EhssError
from .generate import generate, write_files
from .host import HostController
from .verify import envelope


def _step(title: str) -> None:
    print(f"\n=== {title} ===", flush=True)


def main(argv: list[str]) -> int:
    cfg_path = argv[0] if argv else "examples/bench.toml"
    t0 = time.perf_counter()
    try:
        cfg = load(cfg_path)
        _step(f"1. ehss generate {cfg_path} -o build/gen")
        out = write_files(generate(cfg), "build/gen")
        for p in sorted(out.iterdir()):
            if p.is_file():
                print(f"  {p}  ({p.stat().st_size} bytes)")
        _step(f"2. ehss verify {cfg_path}: generated C (gcc, strict) against the double model")
        report = envelope(design(cfg), HostController(cfg).compensate)
        print(report.table())
        from hil.cmd_hil import demo as hil_demo
        from hil.sim import demo_table
        _step("3. ehss sim sine-heavy-load --compensator both (closed loop, no CAN)")
        print(demo_table(cfg, "build/demo/sim"))
        _step("4. ehss hil sine-heavy-load --compensator both (over CAN, default bus)")
        print(hil_demo(cfg_path, "build/demo/hil"))
    except EhssError as e:
        print(f"ehss: error: {e}", file=sys.stderr)
        return 2
    print(f"\ndemo done in {time.perf_counter() - t0:.0f} s "
          f"({'PASS' if report.ok else 'FAIL: error bound broken'})")
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

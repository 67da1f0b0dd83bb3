"""Run in a child process with the sanitizer runtime preloaded (see test_sanitize.py):
build the generated C with UBSan+ASan and compare it with the golden model.

``python -m tests.san_check CONFIG CC N [wide|narrow]``: ``narrow`` forces the ARMv6-M
arithmetic (EHSS_NARROW_ARITH 1) on the host. :class:`ForcedHost` is that build for the other
tests too."""

from __future__ import annotations

import hashlib
import sys

import numpy as np

from ehss import config
from ehss.codegen import design, golden
from ehss.codegen.build import HARNESS, Flavor, build
from ehss.codegen.cache import cache_dir, generated_dir
from ehss.codegen.host import HostController


class ForcedHost(HostController):
    """The generated C for ``cfg`` built on the host with ``EHSS_NARROW_ARITH`` defined to
    ``narrow`` ahead of everything else (as an integrator's -D would), batch harness included."""

    def __init__(self, cfg: config.Config, flavor: Flavor = Flavor(), narrow: int = 1) -> None:
        gen = generated_dir(cfg)
        text = f"#define EHSS_NARROW_ARITH {narrow}\n" + (gen / "ehss_ctrl.c").read_text()
        hdr = (gen / "ehss_ctrl.h").read_text()
        out = cache_dir("forced") / hashlib.sha256((text + hdr).encode()).hexdigest()[:16]
        out.mkdir(parents=True, exist_ok=True)
        (out / "ehss_ctrl.c").write_text(text)
        (out / "ehss_ctrl.h").write_text(hdr)
        self.cfg = cfg
        self.flavor = flavor
        self.mod = build([out / "ehss_ctrl.c", HARNESS / "ehss_batch.c"],
                         [out / "ehss_ctrl.h", HARNESS / "ehss_batch.h"], flavor)
        self.ffi, self.lib = self.mod.ffi, self.mod.lib


def main(cfg_path: str, cc: str, n: int, path: str = "wide") -> int:
    cfg = config.load(cfg_path)
    d = design.design(cfg)
    flavor = Flavor(cc=cc, sanitize=True)
    h = ForcedHost(cfg, flavor, narrow=1) if path == "narrow" else HostController(cfg, flavor)
    rng = np.random.default_rng(23)
    u = rng.integers(-32768, 32768, n)
    p1, ps, pr = (rng.integers(0, 65536, n) for _ in range(3))
    edges_u = np.array([-32768, -32767, -1, 0, 1, 32767])
    edges_p = np.array([0, 1, d.d_min, d.p_max_counts, 65535])
    eu, e1, es, er = (a.ravel() for a in np.meshgrid(edges_u, edges_p, edges_p, edges_p))
    u, p1, ps, pr = (np.concatenate([a, b]) for a, b in ((u, eu), (p1, e1), (ps, es), (pr, er)))
    bad = int(np.sum(h.compensate(u, p1, ps, pr) != golden.compensate(d, u, p1, ps, pr)))
    loop = h.new_loop()
    m = n // 4
    ref = rng.integers(-100, d.x_max_counts + 100, m)
    pos = rng.integers(-100, d.x_max_counts + 100, m)
    on = rng.integers(0, 2, m)
    got = h.loop_run(loop, on, ref, pos, p1[:m], ps[:m], pr[:m])
    want = golden.loop_step_vec(d, on, ref, pos, p1[:m], ps[:m], pr[:m])
    bad += sum(int(np.sum(got[k] != want[k])) for k in want)
    print(f"sanitizer build ({cc}, {path} path): {len(u)} compensator vectors, {m} loop steps, "
          f"{bad} mismatches")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2], int(sys.argv[3]),
                  sys.argv[4] if len(sys.argv) > 4 else "wide"))

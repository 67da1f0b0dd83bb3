"""The generated controller on the host, through cffi, with numpy-in numpy-out batch calls.

:class:`HostController` wraps a build of :func:`codegen.build.build_for_config`; every method
runs its whole batch in C (the harness in ``codegen/harness``), so a million vectors take a
fraction of a second. The sanitizer flavour must be used from a process that was started with
:func:`codegen.build.sanitizer_env`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .build import Flavor, build_for_config
from ehss.config import Config


def _arr(x: ArrayLike, dtype: Any, n: int, name: str) -> NDArray[Any]:
    a = np.asarray(x)
    info = np.iinfo(dtype)
    if a.size and (a.min() < info.min or a.max() > info.max):
        raise OverflowError(f"{name}: values outside {np.dtype(dtype).name} "
                            f"[{info.min}, {info.max}]")
    return np.ascontiguousarray(np.broadcast_to(a.astype(dtype), (n,)))


class HostController:
    """The generated C for one config, built for the host."""

    def __init__(self, cfg: Config, flavor: Flavor = Flavor()) -> None:
        self.cfg = cfg
        self.flavor = flavor
        self.mod = build_for_config(cfg, flavor)
        self.ffi, self.lib = self.mod.ffi, self.mod.lib

    def _ptr(self, a: NDArray[Any], ctype: str) -> Any:
        return self.ffi.cast(f"{ctype} *", self.ffi.from_buffer(a))

    def compensate(self, u: ArrayLike, p1: ArrayLike, ps: ArrayLike, pr: ArrayLike,
                   oil_temp_dc: int | None = None) -> NDArray[np.int64]:
        """ehss_compensate, or with ``oil_temp_dc`` (0.1 degC) ehss_compensate_with the set
        ehss_comp_for_temp gives."""
        n = int(np.broadcast(np.asarray(u), np.asarray(p1), np.asarray(ps),
                             np.asarray(pr)).size)
        ua = _arr(u, np.int16, n, "u_q15")
        a1, a2, a3 = (_arr(v, np.uint16, n, k) for v, k in ((p1, "p1"), (ps, "ps"),
                                                            (pr, "pr")))
        out = np.zeros(n, dtype=np.int16)
        args = (self._ptr(ua, "int16_t"), self._ptr(a1, "uint16_t"), self._ptr(a2, "uint16_t"),
                self._ptr(a3, "uint16_t"), self._ptr(out, "int16_t"), n)
        if oil_temp_dc is None:
            self.lib.ehss_compensate_batch(*args)
        else:
            self.lib.ehss_compensate_temp_batch(oil_temp_dc, *args)
        return out.astype(np.int64)

    def new_loop(self) -> Any:
        loop = self.ffi.new("ehss_loop_t *")
        self.lib.ehss_loop_init(loop)
        return loop

    def loop_run(self, loop: Any, comp_on: ArrayLike, ref: ArrayLike, pos: ArrayLike,
                 p1: ArrayLike, ps: ArrayLike, pr: ArrayLike) -> dict[str, NDArray[np.int64]]:
        """Step ``loop`` once per vector element, in order; returns each step's outputs."""
        n = int(np.broadcast(*(np.asarray(v) for v in (comp_on, ref, pos, p1, ps, pr))).size)
        c = _arr(comp_on, np.uint8, n, "compensator_on")
        r, x = _arr(ref, np.int32, n, "ref"), _arr(pos, np.int32, n, "pos")
        a1, a2, a3 = (_arr(v, np.uint16, n, k) for v, k in ((p1, "p1"), (ps, "ps"),
                                                            (pr, "pr")))
        out = {k: np.zeros(n, dtype=t) for k, t in (("u_cmd", np.int16), ("u_demand", np.int16),
                                                    ("flags", np.uint8), ("fault", np.uint8),
                                                    ("dp", np.uint16))}
        self.lib.ehss_loop_batch(
            loop, self._ptr(c, "uint8_t"), self._ptr(r, "int32_t"), self._ptr(x, "int32_t"),
            self._ptr(a1, "uint16_t"), self._ptr(a2, "uint16_t"), self._ptr(a3, "uint16_t"),
            self._ptr(out["u_cmd"], "int16_t"), self._ptr(out["u_demand"], "int16_t"),
            self._ptr(out["flags"], "uint8_t"), self._ptr(out["fault"], "uint8_t"),
            self._ptr(out["dp"], "uint16_t"), n)
        return {k: v.astype(np.int64) for k, v in out.items()}

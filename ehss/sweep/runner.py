"""A whole sweep: its definition, the cases still to run, running them, the outputs.

:class:`Sweep` is what ``ehss sweep`` and the benchmark drive: :meth:`Sweep.plan` checks the
``--vary`` options and draws the cases, :meth:`Sweep.start` prepares the output folder (and
finds what a resumed sweep has left to do), :meth:`Sweep.run` runs those cases on Dask (or, with
``local=True``, one by one in this process) and stores each finished batch, and
:meth:`Sweep.finish` writes the tables, summary.json and the plots.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from ehss import __version__
from ehss.config import Config, config_sha256
from ehss.config.errors import EhssError
from ehss.hil.sim.loop_in_c import loop_module
from ehss.hil.sim.scenarios import Scenario

from . import store
from .cases import Job, base_config, run_batch
from .engine import run_on_dask
from .plots import plot_sweep
from .spec import Value, Vary, definition, draw_cases, parse_all
from .summary import summarise


@dataclass
class Sweep:
    cfg: Config
    scenario: Scenario
    varies: list[Vary]
    n: int
    seed: int
    cases: list[dict[str, Value]]
    todo: list[int] = field(default_factory=list)

    @classmethod
    def plan(cls, cfg: Config, sc: Scenario, vary: Sequence[str], n: int, seed: int
             ) -> "Sweep":
        if sc.kind != "sine":
            raise EhssError(f"scenario {sc.name}: kind {sc.kind!r}; allowed: a sine scenario "
                            "(the sweep's figures are tracking errors)")
        varies = parse_all(vary, cfg, sc, n)
        cases = draw_cases(varies, n, seed)
        return cls(cfg, sc, varies, n, seed, cases, list(range(len(cases))))

    @property
    def definition(self) -> dict[str, Any]:
        return definition(self.scenario, self.cfg, self.varies, self.n, self.seed)

    @property
    def schema(self) -> Any:
        return store.schema(self.varies)

    @property
    def job(self) -> Job:
        return Job.of(self.cfg, self.scenario)

    def start(self, out: Path, command: Sequence[str], *, resume: bool) -> None:
        """Write DIR/sweep.json; with ``resume`` keep the finished cases of DIR."""
        meta = {"command": list(command), "ehss_version": __version__, "seed": self.seed,
                "keys": [v.key for v in self.varies], "dists": [v.text for v in self.varies],
                "config_sha256": config_sha256(self.cfg), "cases": len(self.cases)}
        store.start(out, self.definition, meta, resume=resume)
        done = {int(r["index"]) for r in store.finished(out, self.schema)}
        self.todo = [i for i in range(len(self.cases)) if i not in done]

    def pending(self) -> list[tuple[int, dict[str, Value]]]:
        return [(i, self.cases[i]) for i in self.todo]

    def run(self, out: Path | None, *, local: bool = False, scheduler: str | None = None,
            workers: int = 1, on_start: Callable[[int, int], None] | None = None,
            on_batch: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
        """Run the pending cases; each finished batch goes into ``out`` (when given) and is
        reported to ``on_batch(cases in it)``. Returns the rows run, in index order."""
        job = self.job
        loop_module(base_config(job))    # build the C loop once, before the workers
        pending = self.pending()
        if not pending:
            return []
        if local:
            if on_start:
                on_start(1, 1)
            results: Any = ([r] for r in (run_batch(job, [c])[0] for c in pending))
        else:
            results = run_on_dask(job, pending, scheduler=scheduler, workers=workers,
                                  on_start=on_start)
        rows: list[dict[str, Any]] = []
        for batch in results:
            if out is not None:
                store.write_batch(out, batch, self.schema)
            rows += batch
            if on_batch:
                on_batch(len(batch))
        return sorted(rows, key=lambda r: int(r["index"]))

    def finish(self, out: Path, *, plots: bool = True) -> tuple[dict[str, Any], list[Path]]:
        """The tables, summary.json and plots from every finished case in ``out``."""
        rows = store.finished(out, self.schema)
        missing = len(self.cases) - len(rows)
        if missing:
            raise EhssError(f"{out}: {missing} cases have no result; run again with --resume")
        written = store.write_tables(out, rows, self.schema)
        summ = summarise(rows)
        (out / "summary.json").write_text(json.dumps(summ, indent=2) + "\n", encoding="utf-8")
        written.append(out / "summary.json")
        if plots:
            written += plot_sweep(out, self.cfg, f"{self.cfg.name}, {self.scenario.name}",
                                  rows, self.varies)
        return summ, written

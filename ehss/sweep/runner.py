"""A whole sweep: its definition, the cases still to run, running them, the outputs.

:class:`Sweep` is what ``ehss sweep`` and the benchmark drive: :meth:`Sweep.plan` checks the
``--vary`` options and the number of cases and draws them, :meth:`Sweep.check` checks the
output folder (and reads what a resumed sweep has done, trusting none of it: see
:mod:`ehss.sweep.store`) without writing, :meth:`Sweep.start` writes sweep.json once the
cluster is reached, :meth:`Sweep.run` runs the cases left on Dask (or, with ``local=True``,
one by one in this process) and stores each finished batch, and :meth:`Sweep.finish` writes
the tables, summary.json and the plots and marks the sweep complete.

A sweep that cannot complete (a batch that kills its workers, a lost scheduler, a full disk,
an interrupt) is marked incomplete in sweep.json with the reason, and its error says how many
cases are finished and that ``--resume`` finishes it (:meth:`Sweep.stopped`); a failed write
is an :class:`~ehss.config.errors.IOFailure` (exit code 1).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from ehss import __version__
from ehss.config import Config, config_sha256
from ehss.config.errors import EhssError, IOFailure
from ehss.config.files import write_text
from ehss.hil.sim.loop_in_c import loop_module
from ehss.hil.sim.scenarios import Scenario

from . import store
from .cases import Job, base_config, run_batch
from .engine import run_on_dask
from .plots import plot_names, plot_sweep
from . import edge_keys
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
        if sc.kind != "sine" or sc.varying_load:
            raise EhssError(f"scenario {sc.name}: kind {sc.kind!r}"
                            + (" with a spring or force profile" if sc.varying_load else "")
                            + "; allowed: a sine scenario with a constant load (the sweep runs "
                            "the closed loop in C; ehss sim runs the others)")
        varies = parse_all(vary, cfg, sc, n)
        for v in varies:
            edge_keys.check(cfg, v)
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

    def check(self, out: Path, *, resume: bool, force: bool = False) -> None:
        """Check ``out`` for this sweep (with ``resume``: the folder of this very sweep, its
        finished batches read and checked; else, with ``force``, files of the names the sweep
        writes are replaced) and find the cases left to run. Writes nothing."""
        store.check_folder(out, self.definition, resume=resume, force=force,
                           outputs=("summary.json", *plot_names(self.varies)))
        done = ({int(r["index"]) for r in store.finished(out, self.schema, self.cases)}
                if resume else set())
        self.todo = [i for i in range(len(self.cases)) if i not in done]

    def start(self, out: Path, command: Sequence[str], *, resume: bool,
              force: bool = False) -> None:
        """Check ``out`` (:meth:`check`) and write DIR/sweep.json, marked incomplete."""
        self.check(out, resume=resume, force=force)
        meta = {"command": list(command), "ehss_version": __version__, "seed": self.seed,
                "keys": [v.key for v in self.varies], "dists": [v.text for v in self.varies],
                "config_sha256": config_sha256(self.cfg), "cases": len(self.cases)}
        store.start(out, self.definition, meta, resume=resume)

    def pending(self) -> list[tuple[int, dict[str, Value]]]:
        return [(i, self.cases[i]) for i in self.todo]

    def run(self, out: Path | None, *, local: bool = False, client: Any = None,
            workers: int = 1, on_start: Callable[[int, int], None] | None = None,
            on_batch: Callable[[int], None] | None = None) -> list[dict[str, Any]]:
        """Run the pending cases (on the cluster of ``client``, or with ``local`` here); each
        finished batch goes into ``out`` (when given) and is reported to ``on_batch(cases in
        it)``. Returns the rows run, in index order. A failure on the way (see the module
        docstring) is raised as :meth:`stopped` says it."""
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
            results = run_on_dask(client, job, pending, workers=workers, on_start=on_start)
        rows: list[dict[str, Any]] = []
        try:
            for batch in results:
                if out is not None:
                    store.write_batch(out, batch, self.schema)
                rows += batch
                if on_batch:
                    on_batch(len(batch))
        except KeyboardInterrupt:
            if out is not None:
                self.stopped(out, KeyboardInterrupt(), 0)
            raise
        except (EhssError, OSError) as e:
            if out is None:
                raise
            raise self.stopped(out, e, len(self.cases) - len(pending) + len(rows)) from None
        return sorted(rows, key=lambda r: int(r["index"]))

    def stopped(self, out: Path, e: BaseException, done: int) -> EhssError:
        """The error of a sweep that stopped with ``done`` cases finished: sweep.json marked
        incomplete with the reason (if it can still be written), the message saying how many
        cases are kept and how to finish."""
        if isinstance(e, KeyboardInterrupt):
            why = "interrupted"
        elif isinstance(e, OSError):
            why = f"{e.strerror or e}"
        else:
            why = str(e)
        try:
            store.mark(out, complete=False, reason=why)
        except EhssError:
            pass                        # sweep.json says "running" still: incomplete too
        text = (f"{why}; the sweep in {out} stopped with {done} of {len(self.cases)} cases "
                "finished and kept: run again with --resume to finish it")
        return IOFailure(text) if isinstance(e, (IOFailure, OSError)) else EhssError(text)

    def finish(self, out: Path, *, plots: bool = True) -> tuple[dict[str, Any], list[Path]]:
        """The tables, summary.json and plots from every finished case in ``out``; then
        sweep.json marked complete."""
        rows = store.finished(out, self.schema, self.cases)
        missing = len(self.cases) - len(rows)
        if missing:
            raise EhssError(f"{out}: {missing} cases have no result; run again with --resume")
        try:
            written = store.write_tables(out, rows, self.schema)
            summ = summarise(rows)
            write_text(out / "summary.json", json.dumps(summ, indent=2) + "\n")
            written.append(out / "summary.json")
            if plots:
                written += plot_sweep(out, self.cfg, f"{self.cfg.name}, {self.scenario.name}",
                                      rows, self.varies)
        except (EhssError, OSError) as e:
            raise self.stopped(out, e, len(rows)) from None
        store.mark(out, complete=True)
        return summ, written

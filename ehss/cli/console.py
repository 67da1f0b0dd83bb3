"""What the command line prints, and where: tables for people, JSON for machines, progress.

One :class:`UI` per invocation, made by ``main`` from the global options and handed to the
subcommand as ``args.ui``:

* people (the default): rich tables and lines on stdout; progress bars on stderr while a step
  runs (only where stderr is a terminal, so logs and captured output stay clean); log records
  of the ``ehss`` logger on stderr through rich's handler (warnings; ``-v`` adds what is done,
  ``-vv`` the details);
* ``-q``: nothing on success; errors still get their one line on stderr;
* ``--json``: one JSON document on stdout (:meth:`UI.emit`) with the full-precision values, no
  tables and no progress (``ehss decode --json`` writes one document per frame, JSON lines).
"""

from __future__ import annotations

import json
import logging
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from rich.console import Console, RenderableType
from rich.logging import RichHandler
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn,
                           TimeElapsedColumn)
from rich.text import Text

from ehss.config.tables import PLAIN_WIDTH, plain, table

log = logging.getLogger("ehss")

# -q, default, -v, -vv and more
LEVELS = (logging.ERROR, logging.WARNING, logging.INFO, logging.DEBUG)

# advance(n=1, *, done=None, of=None, description=None): a running progress bar's step
Advance = Callable[..., None]


class UI:
    """The output of one invocation (see the module docstring)."""

    def __init__(self, *, verbosity: int = 0, quiet: bool = False, json_mode: bool = False):
        self.quiet = quiet
        self.json = json_mode
        self._bar: Progress | None = None
        # without a file, rich writes to sys.stdout/sys.stderr as they are at each print
        self.out = Console(highlight=False)
        self.err = Console(stderr=True, highlight=False)
        if not self.err.is_terminal:   # log lines into a file or a pipe: not wrapped at 80
            self.err = Console(stderr=True, highlight=False, width=PLAIN_WIDTH)
        handler = RichHandler(console=self.err, show_path=False, show_time=verbosity >= 2,
                              rich_tracebacks=False, markup=False)
        for h in list(log.handlers):
            log.removeHandler(h)
        log.addHandler(handler)
        log.propagate = False
        log.setLevel(LEVELS[0] if quiet else LEVELS[min(1 + verbosity, len(LEVELS) - 1)])

    @property
    def people(self) -> bool:
        """Whether tables and lines for people are printed."""
        return not (self.quiet or self.json)

    @property
    def live(self) -> bool:
        """Whether progress bars are drawn (people output on a terminal)."""
        return self.people and self.err.is_terminal

    def show(self, *renderables: RenderableType) -> None:
        """Print tables or lines for people (nothing with -q or --json)."""
        if not self.people:
            return
        renderables = tuple(Text(r) if isinstance(r, str) else r for r in renderables)
        if self.out.is_terminal:
            for r in renderables:
                self.out.print(r)
        else:   # a file or a pipe: plain text, no padding, the same width everywhere
            sys.stdout.write(plain(*renderables))
            sys.stdout.flush()

    def files(self, paths: Iterable[str | Path], title: str = "wrote") -> None:
        """The table of files written: path and size."""
        rows = [(str(p), f"{Path(p).stat().st_size:,}") for p in paths]
        self.show(table(("file", "bytes"), rows, title=title))

    def emit(self, doc: Any) -> None:
        """With --json: the command's JSON document on stdout, one line."""
        if self.json:
            sys.stdout.write(json.dumps(doc, default=jsonable) + "\n")
            sys.stdout.flush()

    def begin(self, description: str, total: float | None = None) -> Advance:
        """Start a progress bar on stderr (ending the one running): ``total`` steps, or None
        for a pulsing bar of one step whose length is unknown. Returns ``advance(n=1, *,
        done=None, of=None, description=None)``. Draws nothing off a terminal, with -q or
        with --json. :meth:`end` (or the end of the command) removes it."""
        self.end()
        bar = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                       MofNCompleteColumn() if total is not None else TextColumn(""),
                       TimeElapsedColumn(), console=self.err, transient=True,
                       disable=not self.live, redirect_stdout=False, redirect_stderr=False)
        bar.start()
        self._bar = bar
        task = bar.add_task(description, total=total)
        log.info("%s", description)

        def advance(n: float = 1, *, done: float | None = None, of: float | None = None,
                    description: str | None = None) -> None:
            """Move the bar n steps on, or to ``done`` of ``of``."""
            kw: dict[str, Any] = {"description": description} if description else {}
            if done is None:
                kw["advance"] = n
            else:
                kw["completed"] = done
            if of is not None:
                kw["total"] = of
            bar.update(task, **kw)

        return advance

    def end(self) -> None:
        """Remove the running progress bar, if any."""
        bar, self._bar = self._bar, None
        if bar is not None:
            bar.stop()

    @contextmanager
    def progress(self, description: str, total: float | None = None) -> Iterator[Advance]:
        """:meth:`begin` for the steps inside the block, :meth:`end` after it."""
        advance = self.begin(description, total)
        try:
            yield advance
        finally:
            self.end()


def jsonable(o: Any) -> Any:
    """JSON for what the documents may hold beside plain data: numpy values, paths."""
    return o.tolist() if hasattr(o, "tolist") else str(o)


def ui_of(args: Any) -> UI:
    """The invocation's UI (a default one when a command's run is called without main)."""
    ui = getattr(args, "ui", None)
    return ui if isinstance(ui, UI) else UI()

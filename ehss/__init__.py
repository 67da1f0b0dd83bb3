"""ehss: fixed-point C for the laminar-flow compensator and P loop of an electro-hydraulic servo
axis, generated from a bench description, proven, run in the loop and built for Cortex-M.

One import root for the repository's folders (see pyproject.toml): ``ehss.codegen`` is
``codegen/``, ``ehss.hil`` is ``hil/`` (``ehss.hil.sim``, ``ehss.hil.native``, ``ehss.hil.rig``),
``ehss.firmware`` is ``firmware/``, ``ehss.templates`` is ``templates/``, ``ehss.examples`` is
``examples/``. This folder holds ``ehss.config`` (the bench description, at the bottom) and, on
top, ``ehss.identify``, ``ehss.sweep``, ``ehss.report``, ``ehss.bench`` and ``ehss.cli``.
``docs/architecture.md`` draws the layers.
"""

__version__ = "0.1.0"

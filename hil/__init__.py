"""ehss hardware-in-the-loop rig: the simulated plant, closed-loop runs and the CAN bench.

Without CAN (``ehss sim``): :mod:`~ehss.hil.scenarios` (the experiments as data),
:mod:`~ehss.hil.plant` (the bench's physics), :mod:`~ehss.hil.sensors` (quantised readings),
:mod:`~ehss.hil.controllers` (generated C or double model), :mod:`~ehss.hil.closed_loop` (the
runs), :mod:`~ehss.hil.records` (columns and summaries), :mod:`~ehss.hil.outputs` and
:mod:`~ehss.hil.plots` (what is written), :mod:`~ehss.hil.sim` (the entry point) and
:mod:`~ehss.hil.paper` (the paper's numbers to compare with).

Over CAN (``ehss hil``): :mod:`~ehss.hil.can_bus` (bus specs), :mod:`~ehss.hil.plant_node` (the
plant behind frames), :mod:`~ehss.hil.plant_proc` (the plant as thread or process),
:mod:`~ehss.hil.node` (the controller nodes), :mod:`~ehss.hil.host` (the host's frames) and
:mod:`~ehss.hil.hil` (one run: start, drive, account, write); faults: :mod:`~ehss.hil.plant_faults`
(the plant's kinds), :mod:`~ehss.hil.inject` (``--inject`` and the host's kinds),
:mod:`~ehss.hil.campaign` (``ehss faults``); :mod:`~ehss.hil.prebuild` builds everything ahead of
a VM run.
"""

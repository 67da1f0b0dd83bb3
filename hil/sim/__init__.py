"""The simulation: the bench's closed loop without CAN (``ehss sim``; the sweeps' cases).

:mod:`.scenarios` (the experiments as data, ``scenarios/*.toml``), :mod:`.plant` (the bench's
physics; its C inner loop ``plant_core.c``), :mod:`.flow_table` (the plant's measured-map law),
:mod:`.flow_sample` (a steady flow test of the simulated valve), :mod:`.sensors` (quantised
readings), :mod:`.controllers` (generated C or the double model), :mod:`.loop_stepped` (the
loop stepped from Python), :mod:`.loop_in_c` (the sine loop in C end to end, ``loop_in_c.c``),
:mod:`.records` (columns and summaries), :mod:`.outputs` and :mod:`.plots` (what is written),
:mod:`.run_scenario` (``ehss sim``'s entry point), :mod:`.paper` (the paper's numbers).
"""

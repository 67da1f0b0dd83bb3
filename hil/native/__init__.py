"""The native real-time plant: the plant's C core, the generated CAN code and a CAN transport in
one executable (``plant_main.c`` and the ``plant_*.c`` beside it, one job a file).

:mod:`.build` compiles it, :mod:`.params_file` writes the parameter file it reads
(``plant_params.h``), :mod:`.result_file` reads the result file it writes, :mod:`.standalone`
runs it with no bus (its timing and its cost), :mod:`.plant_faults` names the faults a plant on
the bus injects and the reasons it rejects frames (the executable's ``plant_faults.c`` and the
Python plant of :mod:`ehss.hil.rig.plant_on_bus` implement them). Starting it as the plant of a
CAN run is the rig's (:mod:`ehss.hil.rig.native_plant_peer`).
"""

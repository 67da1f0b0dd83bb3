"""The CAN rig: plant, controller node and bus master on one bus (``ehss hil``, ``ehss faults``).

:mod:`.can_bus` (bus specs, opening buses), :mod:`.can_log` (the run's CAN log),
:mod:`.stdio_bridge` (frames between a bus and a child process), :mod:`.controller_nodes` (the
Python and native controller nodes), :mod:`.plant_on_bus` (the Python plant behind frames),
:mod:`.native_plant_peer` (the native plant executable as a run's plant), :mod:`.plant_peer`
(the plant as a thread, a process or the native executable), :mod:`.bus_master` (setpoints out;
sensors, commands and status in), :mod:`.inject` (``--inject``), :mod:`.hil_run` (one run:
start, drive, account, write), :mod:`.fault_campaign` (``ehss faults``), :mod:`.prebuild`
(everything built ahead of a VM run), ``vm/`` (the real-SocketCAN VM).
"""

"""ehss's rig: the bench simulated, on a CAN bus, and as a native real-time plant, in three rooms.

- :mod:`ehss.hil.sim`: the simulation without CAN (``ehss sim``): scenarios, the plant's physics
  and its C core, sensors, controllers, the closed loops (stepped from Python, and in C end to
  end), records, outputs and plots. It imports neither of the other two.
- :mod:`ehss.hil.native`: the native real-time plant: the C executable (the plant core of the
  simulation, the generated CAN code and a transport), its build, its parameter and result files
  and the plant's injectable faults. It imports the simulation.
- :mod:`ehss.hil.rig`: the CAN rig (``ehss hil``, ``ehss faults``, ``ehss node``): buses, the
  bus master, the controller nodes, the plant on the bus (a thread, a process or the native
  plant), fault injection, the campaign, the VM of the real-SocketCAN tier. It imports both.
"""

"""The paper's measured numbers (Zeng, Tan, Yang 2021, sec. 6.3), one place for every table.

The rig's results are set beside these: ``ehss demo`` prints them next to its own, and tests
can hold the simulation against them.
"""

from __future__ import annotations

# sine-heavy-load: the largest position error, without / with the compensator (mm)
PAPER_MAX_ERROR_MM = {False: 0.8, True: 0.4}
PAPER_P1_MPA = (2.0, 4.2)      # the swing of the chamber pressure P_1 (MPa)
PAPER_DP_MPA = (0.8, 3.0)      # the valve drop P_S - P_1 (MPa)

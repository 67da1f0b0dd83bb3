"""``ehss tune``: the position gain from the axis's hydraulics, checked in closed loop
(docs/tune.md).

:mod:`.hydraulics` is the axis's hydraulic natural frequency and damping over the stroke and
the loop's velocity gain, :mod:`.rule` the recommended gain and its margins, :mod:`.check` the
closed-loop runs of the candidate gains, :mod:`.tuned` the config written with the chosen one.
"""

"""``ehss identify``: the valve's edges fitted to the data an engineer has (docs/identify.md).

:mod:`.edge_law` is the laws of one metering edge (paper, pcr) with their derivatives,
:mod:`.problem` the robust least-squares problem over one or more edges, its intervals and its
information criterion, :mod:`.solve` the loop that holds what the data cannot identify,
:mod:`.holds` the values ``--fix`` holds, :mod:`.fit` the fit of a flow test and the choice of
each edge's model, :mod:`.datasheet` a datasheet's rows as points of single edges,
:mod:`.run_data` the closed-loop records read, :mod:`.run_fit` the fit to them from the
chambers' oil balance, :mod:`.replay` the logged command replayed through a plant,
:mod:`.fitted` FITTED.toml, :mod:`.record` FITTED.identify.json, :mod:`.plots` the figures,
and :mod:`.synthetic` flow tests and datasheets sampled from the plant with known parameters
(tests, docs).
"""

"""Example bench configs (package data): the paper's bench, the same bench as a CANopen device
(bench-cia408.toml, docs/canopen.md), a 21 MPa variant, an oil that warms, and the example flow
test (flowtest.csv) with the plant it was made on and its generator,
``python -m ehss.examples.make_flowtest`` (docs/plant.md)."""

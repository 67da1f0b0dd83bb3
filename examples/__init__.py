"""Example bench configs (package data): the paper's bench, the same bench as a CANopen device
(bench-cia408.toml, docs/canopen.md), a 21 MPa variant, a 0.5 ms axis on CAN FD, an oil that
warms, and the example flow test (flowtest.csv) with the plant it was made on and its
generator, ``python -m ehss.examples.make_flowtest`` (docs/plant.md)."""

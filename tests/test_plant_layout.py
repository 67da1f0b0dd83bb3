"""The plant's vector layout has one definition (ehss.hil.sim.plant_layout): the header the C
includes is current, means what the Python tuples mean, and the plant's vectors follow it."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from ehss.config import Config
from ehss.hil.sim import plant_layout
from ehss.hil.sim.plant import Plant


def test_the_packaged_header_is_current() -> None:
    """plant_layout.h is exactly what the definition writes (`python -m ehss.hil.sim.plant_layout`
    rewrites it)."""
    assert plant_layout.header_path().read_text() == plant_layout.header_text()
    assert plant_layout.main(["--check"]) == 0


def test_the_header_compiled_gives_the_python_indices(tmp_path: Path) -> None:
    """Every C name of the header, compiled, has the index of its name in the Python tuples."""
    names = ([(f"ST_{n.upper()}", i) for i, n in enumerate(plant_layout.STATE)]
             + [(f"K_{n.upper()}", i) for i, n in enumerate(plant_layout.SCALARS)]
             + [(f"E_{n.upper()}", i) for i, n in enumerate(plant_layout.EDGE_FIELDS)]
             + [(f"LAW_{n.upper()}", i) for i, n in enumerate(plant_layout.LAWS)]
             + [("EHSS_PLANT_NSTATE", len(plant_layout.STATE)),
                ("K_EDGES", len(plant_layout.SCALARS)),
                ("E_FIELDS", len(plant_layout.EDGE_FIELDS)),
                ("EHSS_PLANT_NPARAMS", len(plant_layout.PARAMS))])
    src = tmp_path / "layout.c"
    src.write_text('#include <stdio.h>\n#include "plant_layout.h"\nint main(void) {\n'
                   + "".join(f'    printf("%s %d\\n", "{n}", (int){n});\n' for n, _ in names)
                   + "    return 0;\n}\n")
    exe = tmp_path / "layout"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I",
                    str(plant_layout.header_path().parent), str(src), "-o", str(exe)],
                   check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert [tuple(ln.split()) for ln in out.splitlines()] == [(n, str(i)) for n, i in names]


@pytest.mark.parametrize("edge_block", range(4))
def test_the_plant_vectors_follow_the_layout(bench_cfg: Config, edge_block: int) -> None:
    """The parameter vector holds each value at its layout index, the edges in their blocks."""
    plant = Plant(bench_cfg, backend="numpy")
    vec = plant.params.vector()
    assert len(vec) == len(plant_layout.PARAMS)
    for name in plant_layout.SCALARS:
        assert vec[plant_layout.PARAMS.index(name)] == getattr(plant.params, name)
    edge = list(plant.params.edges)[edge_block]
    law = plant.params.edges[edge]
    start = len(plant_layout.SCALARS) + edge_block * len(plant_layout.EDGE_FIELDS)
    assert vec[start:start + len(plant_layout.EDGE_FIELDS)] == tuple(
        getattr(law, f) for f in plant_layout.EDGE_FIELDS)
    assert plant.state.shape == (len(plant_layout.STATE),)

"""`make golden`: regenerate the golden files in tests/golden_files/<config>/ (the one explicit
command that may change them; test_golden_files.py compares against them exactly)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from ehss import config
from ehss.codegen.generate import generate

from .conftest import GOLDEN_CONFIGS

GOLDEN = Path(__file__).resolve().parent / "golden_files"


def main() -> int:
    for name, path in sorted(GOLDEN_CONFIGS.items()):
        out = GOLDEN / name
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        for fname, text in generate(config.load(path)).items():
            (out / fname).write_text(text, encoding="utf-8", newline="\n")
            print(out / fname)
    return 0


if __name__ == "__main__":
    sys.exit(main())

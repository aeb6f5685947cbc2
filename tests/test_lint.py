"""The code base passes ruff (the configuration in pyproject.toml).

ruff runs from the environment the tests run in (``python -m ruff``), so it is
the version the ``test`` extra pins, not whatever ``ruff`` comes first on PATH.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    out = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "src", "tests", "examples", "benchmarks"],
        cwd=ROOT, capture_output=True, text=True, check=False,
    )
    assert out.returncode == 0, out.stdout + out.stderr

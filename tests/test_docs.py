"""The documentation site builds with no warning, and its API reference is complete.

Runs the real Sphinx build (``sphinx-build -W``: any warning, such as a broken
cross-reference or a docstring that docutils cannot parse, fails it) into a
temporary folder. The notebooks are executed by ``tests/test_notebooks.py``; here
they are rendered without running (``INSGNSS_DOCS_EXECUTE=off``), so that the two
tests do not pay for the same work twice. Intersphinx reads the local inventories
that ``docs/conf.py`` writes: no network is needed.
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import insgnss

pytestmark = pytest.mark.slow  # the whole site: tens of seconds

DOCS = Path(__file__).resolve().parents[1] / "docs"


def public_modules() -> list[str]:
    names = ["insgnss"]
    for info in pkgutil.walk_packages(insgnss.__path__, "insgnss."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html")
    env = {**os.environ, "INSGNSS_DOCS_EXECUTE": "off", "INSGNSS_DOCS_INTERSPHINX": "local"}
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(out / ".doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, env=env, timeout=900,
    )
    assert proc.returncode == 0, f"sphinx-build failed:\n{proc.stderr[-6000:]}"
    return out


def test_build_has_no_warnings_and_every_page(site):
    for page in ("index", "install", "troubleshooting", "changelog", "seed_equations",
                 "error_model", "notebooks/index", "notebooks/quickstart", "api/index"):
        assert (site / f"{page}.html").is_file(), page
    # the seed's equations are set as mathematics, numbered as in the lecture
    html = (site / "seed_equations.html").read_text()
    for n in range(1, 6):
        assert f"\\tag{{6.{n}}}" in html


def test_api_reference_lists_every_public_name(site):
    missing = []
    for name in public_modules():
        page = site / "api" / "generated" / f"{name}.html"
        if not page.is_file():
            missing.append(name)
            continue
        ids = set(re.findall(r'id="([^"]+)"', page.read_text()))
        mod = importlib.import_module(name)
        for obj in getattr(mod, "__all__", ()):
            value = getattr(mod, obj)
            documentable = callable(value) and getattr(value, "__module__", name) == name
            if documentable and f"{name}.{obj}" not in ids:
                missing.append(f"{name}.{obj}")
    assert not missing, f"not in the API reference: {missing}"


def test_intersphinx_links_resolve_offline(site):
    html = (site / "api" / "generated" / "insgnss.results.html").read_text()
    assert "https://pandas.pydata.org/docs/reference/api/pandas.DataFrame.html" in html
    assert "https://numpy.org/doc/stable/reference/generated/numpy.ndarray.html" in html

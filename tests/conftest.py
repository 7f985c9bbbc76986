"""Shared fixtures and the hypothesis profiles.

The helpers live in ``tests/helpers.py`` (importable as ``from helpers import base_doc``); they
are re-exported here for the modules that still import them from ``conftest``.

Hypothesis runs derandomised by default (profile ``ci``: the same examples every run, no example
database, so no ``.hypothesis/`` folder): a failure is reproduced by rerunning. Set
``HYPOTHESIS_PROFILE=explore`` to draw new random examples (database under the system's temporary
folder, out of the repository).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from helpers import EXAMPLES, base_doc
from hypothesis import settings
from hypothesis.database import DirectoryBasedExampleDatabase

__all__ = ["EXAMPLES", "base_doc"]

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile(
    "explore", database=DirectoryBasedExampleDatabase(
        str(Path(tempfile.gettempdir()) / "matap-hypothesis")))
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def doc() -> dict:
    return base_doc()

"""Shared fixtures and the hypothesis profiles.

The helpers live in ``tests/helpers.py`` (importable as ``from helpers import base_doc``); they
are re-exported here for the modules that still import them from ``conftest``.

Hypothesis runs derandomised by default (profile ``ci``: the same examples every run, no example
database, so no ``.hypothesis/`` folder): a failure is reproduced by rerunning. Set
``HYPOTHESIS_PROFILE=explore`` to draw new random examples (database under the system's temporary
folder, out of the repository; so is hypothesis' own cache).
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

try:  # hypothesis' own cache (.hypothesis/constants) goes out of the repository too
    from hypothesis.configuration import set_hypothesis_home_dir

    set_hypothesis_home_dir(os.environ.get("HYPOTHESIS_STORAGE_DIRECTORY")
                            or Path(tempfile.gettempdir()) / "matap-hypothesis")
except ImportError:  # older hypothesis: nothing to move
    pass

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile(
    "explore", database=DirectoryBasedExampleDatabase(
        str(Path(tempfile.gettempdir()) / "matap-hypothesis" / "examples")))
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def doc() -> dict:
    return base_doc()

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Keep the tests that share an expensive module fixture on one xdist worker (``--dist loadgroup``).

    Every other test is handed out on its own, so the two workers finish together instead of one waiting
    for the other's last file.  Runs before xdist reads the ``xdist_group`` marks.
    """
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        shared = sorted({d.baseid for defs in info.name2fixturedefs.values() for d in defs
                         if d.scope != "function" and d.baseid})
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))

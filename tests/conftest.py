import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """Schedule for two xdist workers (``--dist loadgroup``) that finish together.

    The tests that share an expensive module fixture stay on one worker (grouped by the fixture's module;
    xdist hands out the groups first).  Every other test is handed out on its own, the ``slow`` ones first,
    so that no long test is left for the end (longest first).  Runs before xdist reads the ``xdist_group``
    marks.
    """
    grouped = set()
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        shared = sorted({d.baseid for defs in info.name2fixturedefs.values() for d in defs
                         if d.scope != "function" and d.baseid}) if info is not None else []
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0]))
            grouped.add(item.nodeid)
    single = sorted((it for it in items if it.nodeid not in grouped),
                    key=lambda it: it.get_closest_marker("slow") is None)  # stable: the slow ones first
    rest = iter(single)
    items[:] = [it if it.nodeid in grouped else next(rest) for it in items]

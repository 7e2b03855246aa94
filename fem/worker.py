"""What a worker process needs, imported once by the worker server (``multiprocessing``'s forkserver).

:func:`fem.sweep.process_pool` forks its workers from a server process that has imported this module, so
each worker starts with the FEM stack, gmsh, xarray and matplotlib's Agg back-end already loaded (a spawned
worker imported them itself: ~1.2 s of CPU per worker, per command).  ``pipeline.py`` starts the server at
the very beginning of a command that may use workers, so these imports run on the second core while the
command's own process imports the same stack.
"""

import os
import tempfile

import gmsh  # noqa: F401
import matplotlib.backends.backend_agg  # noqa: F401  (the figures are built without pyplot, saved by Agg)
import matplotlib.figure  # noqa: F401
import matplotlib.tri  # noqa: F401
import xarray

import fem.figures  # noqa: F401
import fem.sweep  # noqa: F401
import fem.transient  # noqa: F401

# xarray imports dask, pandas' writers and its netCDF back-end only at the first Dataset it builds and writes
# (~0.6 s): do it here, once, on a throwaway table
with tempfile.TemporaryDirectory() as _d:
    _ds = xarray.Dataset({"v": (("x",), [0.0])}, coords={"x": [0.0]})
    _ds.to_netcdf(os.path.join(_d, "warm.nc"), engine="h5netcdf")
    _ds.to_dataframe().to_csv(os.path.join(_d, "warm.csv"))

"""The six scipy.special functions the statistics use, without scipy.special's package import.

`import scipy.special` runs its __init__, which sets up the array-API backends (array_api_compat
clones numpy's namespace, which imports numpy.f2py, numpy.testing, numpy.ma, ...): 0.3-0.7 s of
every `camsensor analyze`, for six scalar functions. The functions live in the compiled module
scipy.special._ufuncs, which needs four sibling extension modules and nothing of the package's
Python code. So each of them is loaded from its file, the way importlib's documentation shows
for importing a module directly (find its spec, make the module, register it under its own
name, run it), siblings first. A later `import scipy.special` (scipy.stats, tests) finds these
modules registered and uses them: the functions are scipy.special's own objects, and every
number is scipy's (tests/core/test_normality_scipy.py compares bit for bit).

If scipy.special is already imported, or this scipy's layout differs (a module missing, or
_ufuncs needing more), the ordinary import is used: slower, the same numbers.
tests/core/test_special.py checks that the installed scipy takes the fast path.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys

# _ufuncs imports these when it is initialised (Cython cimports); they import nothing of scipy.special
_SIBLINGS = ("_special_ufuncs", "_ufuncs_cxx", "_gufuncs", "_ellip_harm_2")


def _load_from_file(name: str, folder: str):
    """scipy.special.<name> from its file in `folder`, registered under its own name."""
    full = f"scipy.special.{name}"
    if full in sys.modules:
        return sys.modules[full]
    path = next((os.path.join(folder, name + suffix) for suffix in importlib.machinery.EXTENSION_SUFFIXES
                 if os.path.isfile(os.path.join(folder, name + suffix))), None)
    if path is None:
        raise ImportError(f"no compiled {full} in {folder}")
    spec = importlib.util.spec_from_file_location(full, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[full] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[full]   # as the import system does with a module that failed to load
        raise
    return module


def _ufuncs():
    if "scipy.special" not in sys.modules:
        import scipy

        folder = os.path.join(os.path.dirname(scipy.__file__), "special")
        try:
            for name in _SIBLINGS:
                _load_from_file(name, folder)
            return _load_from_file("_ufuncs", folder)
        except ImportError:   # another scipy layout: the ordinary import below
            pass
    import scipy.special

    return scipy.special


_u = _ufuncs()
chdtrc = _u.chdtrc
gammaincinv = _u.gammaincinv
log_ndtr = _u.log_ndtr
ndtr = _u.ndtr
ndtri = _u.ndtri
stdtrit = _u.stdtrit

__all__ = ["chdtrc", "gammaincinv", "log_ndtr", "ndtr", "ndtri", "stdtrit"]

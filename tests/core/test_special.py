"""core/special.py: scipy.special's own functions, without its package import, and the plain
import whenever that cannot be done.

Oracles: identity with scipy.special's objects (the same compiled ufuncs, so every number is
scipy's); sys.modules of a fresh interpreter for which path was taken."""

import subprocess
import sys
from pathlib import Path

import camsensor.core.special as special

NAMES = special.__all__


def run(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def test_fast_path_skips_the_package_import_and_gives_scipys_own_functions():
    out = run("import sys\n"
              "import camsensor.core.special as s\n"
              "fast = 'scipy.special' not in sys.modules and 'scipy.special._ufuncs' in sys.modules\n"
              "import scipy.special\n"
              f"same = all(getattr(s, n) is getattr(scipy.special, n) for n in {NAMES!r})\n"
              "print(fast, same)")
    assert out == "True True"


def test_scipy_special_imported_first_is_used_as_it_is():
    out = run("import scipy.special, camsensor.core.special as s\n"
              f"print(all(getattr(s, n) is getattr(scipy.special, n) for n in {NAMES!r}))")
    assert out == "True"


def test_another_layout_falls_back_to_the_plain_import():
    # _ufuncs told of only one of the siblings it needs: loading it imports the package, fails
    # on the half-made module, and the plain import must still give scipy.special's functions
    source = Path(special.__file__).read_text()
    variant = source.replace('_SIBLINGS = ("_special_ufuncs", "_ufuncs_cxx", "_gufuncs", "_ellip_harm_2")',
                             '_SIBLINGS = ("_ufuncs_cxx",)')
    assert variant != source
    out = run("import types\n"
              f"m = types.ModuleType('special_variant'); exec(compile({variant!r}, 'special_variant', 'exec'), m.__dict__)\n"
              "import scipy.special\n"
              f"print(all(getattr(m, n) is getattr(scipy.special, n) for n in {NAMES!r}), float(m.ndtri(0.975)))")
    assert out == "True 1.959963984540054"

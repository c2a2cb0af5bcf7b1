"""The core stays pure: importing it loads no web framework, no database and no server."""

import subprocess
import sys

FORBIDDEN = ("fastapi", "starlette", "uvicorn", "sqlite3", "pydantic", "multipart", "plotly")


def test_core_imports_no_web_framework_and_no_database():
    code = (
        "import sys, pkgutil, importlib, camsensor.core as core\n"
        "for m in pkgutil.walk_packages(core.__path__, 'camsensor.core.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = [m for m in {FORBIDDEN!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"camsensor.core pulled in: {out.stdout.strip()}"

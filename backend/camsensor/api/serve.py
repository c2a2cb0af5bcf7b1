"""Running the service: `serve(...)`, what `camsensor serve` calls."""

from __future__ import annotations

import logging
import re
import sys

from ..settings import Settings
from ..store.lock import DataDirLock

log = logging.getLogger("camsensor.server")

def serve(host: str | None = None, port: int | None = None, data_dir: str | None = None, **overrides) -> None:
    """Start uvicorn with create_app; arguments that are None fall back to CAMSENSOR_* / defaults."""
    import uvicorn

    from .app import create_app   # uvicorn and the app load only when serving

    try:
        settings = Settings.from_env(host=host, port=port, data_dir=data_dir, **overrides)
        app = create_app(settings)
        probe = DataDirLock(settings.data_dir)   # fail here with one line, not in uvicorn's startup
        probe.acquire()
        probe.release()
    except (ValueError, RuntimeError) as exc:   # bad setting, unusable data dir: say so, don't crash-loop noisily
        print(f"camsensor serve: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    app.state.runner.warm_up()
    print(f"camsensor {settings.data_dir.resolve()} -> http://{settings.host}:{settings.port}/", file=sys.stderr)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=settings.log_level)
    logging.getLogger("uvicorn.access").addFilter(RedactToken())   # after Config has set up logging
    uvicorn.Server(config).run()


class RedactToken(logging.Filter):
    """Keep the API token out of the access log: `?access_token=...` (image and download URLs) -> `***`."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(_TOKEN_IN_URL.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        return True


_TOKEN_IN_URL = re.compile(r"((?:^|[?&])access_token=)[^&\s]*")

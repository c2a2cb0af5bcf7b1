"""Running the service: `serve(...)`, what `camsensor serve` calls."""

from __future__ import annotations

import logging
import re
import sys

from ..settings import Settings
from ..store.lock import DataDirLock

log = logging.getLogger("camsensor.server")

def serve(host: str | None = None, port: int | None = None, data_dir: str | None = None, tls: bool = False,
          tls_cert: str | None = None, tls_key: str | None = None, **overrides) -> None:
    """Start uvicorn with create_app; arguments that are None fall back to CAMSENSOR_* / defaults.
    tls: serve https with tls_cert/tls_key, or a self-signed certificate kept in the data dir (api/tls.py)."""
    import uvicorn

    from .app import create_app   # uvicorn and the app load only when serving

    try:
        settings = Settings.from_env(host=host, port=port, data_dir=data_dir, **overrides)
        app = create_app(settings)
        probe = DataDirLock(settings.data_dir)   # fail here with one line, not in uvicorn's startup
        probe.acquire()
        probe.release()
        ssl = _tls_files(settings, tls, tls_cert, tls_key)
    except (ValueError, RuntimeError) as exc:   # bad setting, unusable data dir: say so, don't crash-loop noisily
        print(f"camsensor serve: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    app.state.runner.warm_up()
    scheme = "https" if ssl else "http"
    print(f"camsensor {settings.data_dir.resolve()} -> {scheme}://{settings.host}:{settings.port}/", file=sys.stderr)
    if ssl:
        _print_phone_address(app, settings)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=settings.log_level,
                            ssl_certfile=ssl and str(ssl[0]), ssl_keyfile=ssl and str(ssl[1]))
    logging.getLogger("uvicorn.access").addFilter(RedactToken())   # after Config has set up logging
    uvicorn.Server(config).run()


class RedactToken(logging.Filter):
    """Keep the API token out of the access log: `?access_token=...` (image and download URLs) -> `***`."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(_TOKEN_IN_URL.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args)
        return True


_TOKEN_IN_URL = re.compile(r"((?:^|[?&])access_token=)[^&\s]*")


def _tls_files(settings: Settings, tls: bool, cert: str | None, key: str | None):
    """(cert, key) to serve https with, or None for http."""
    from .tls import check_pair, lan_address, self_signed

    if cert or key:
        return check_pair(cert, key)
    if not tls:
        return None
    return self_signed(settings.data_dir, [lan_address()] if settings.host in ("0.0.0.0", "::") else [settings.host])


def _print_phone_address(app, settings: Settings) -> None:
    """The https address a phone on the LAN opens, and its QR code (the capture page shows it too)."""
    from .tls import lan_address, qr_text

    host = lan_address() if settings.host in ("0.0.0.0", "::") else settings.host
    url = f"https://{host}:{settings.port}/"
    app.state.public_url = url
    if settings.host in ("127.0.0.1", "localhost", "::1"):
        print("camsensor: serving https on this machine only; for a phone on the LAN start with --host 0.0.0.0",
              file=sys.stderr)
    print(f"camsensor: open {url} on a phone on the same network (accept the self-signed certificate once):\n"
          + qr_text(url), file=sys.stderr)

"""`camsensor serve --tls`: https with a self-signed certificate generated into the data dir, and with a
given one. Oracle: Python's ssl module verifying the server against that very certificate (name and
chain), and the certificate's own subjectAltName as openssl prints it."""

from __future__ import annotations

import json
import shutil
import socket
import ssl
import subprocess
import sys
import time
import urllib.request

import pytest

from camsensor.api import tls

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _https_health(port: int, cafile, deadline_s: float = 60) -> dict:
    context = ssl.create_default_context(cafile=str(cafile))
    end = time.monotonic() + deadline_s
    while True:
        try:
            with urllib.request.urlopen(f"https://127.0.0.1:{port}/api/health", context=context, timeout=5) as r:
                return json.loads(r.read())
        except (OSError, ssl.SSLError):
            if time.monotonic() > end:
                raise
            time.sleep(0.3)


def test_self_signed_certificate_names_the_hosts_and_is_reused(tmp_path):
    cert, key = tls.self_signed(tmp_path, ["192.168.1.5", "lab-pc.local"])
    text = subprocess.run(["openssl", "x509", "-in", str(cert), "-noout", "-ext", "subjectAltName"],
                          capture_output=True, text=True, check=True).stdout
    for name in ("DNS:localhost", "IP Address:127.0.0.1", "IP Address:192.168.1.5", "DNS:lab-pc.local"):
        assert name in text
    assert (key.stat().st_mode & 0o777) == 0o600
    before = cert.read_bytes()
    assert tls.self_signed(tmp_path, ["10.0.0.1"])[0].read_bytes() == before   # kept, not regenerated


def test_serve_tls_answers_https_with_its_certificate(tmp_path):
    port = _free_port()
    data = tmp_path / "data"
    proc = subprocess.Popen([sys.executable, "-m", "camsensor", "serve", "--port", str(port), "--data-dir", str(data),
                             "--no-demo", "--tls"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        cert = data / "tls" / "camsensor-selfsigned.crt"
        end = time.monotonic() + 60
        while not cert.exists() and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.2)
        assert _https_health(port, cert)["status"] == "ok"
    finally:
        proc.terminate()
        out = proc.communicate(timeout=20)[0]
    assert f"https://127.0.0.1:{port}/" in out
    assert "▄" in out or "█" in out   # the QR code of the phone's address


def test_given_certificate_pair_is_checked(tmp_path):
    with pytest.raises(ValueError, match="both"):
        tls.check_pair(str(tmp_path / "c.pem"), None)
    with pytest.raises(ValueError, match="does not exist"):
        tls.check_pair(str(tmp_path / "c.pem"), str(tmp_path / "k.pem"))

"""HTTPS for `camsensor serve --tls`: a browser gives a page the camera (getUserMedia) only in a secure
context, which beyond localhost means https. A phone on the LAN therefore needs TLS: with a given
certificate and key, or a self-signed one generated once (openssl) and kept in the data dir.

Also the address a phone should open (this machine's LAN address) and its QR code."""

from __future__ import annotations

import ipaddress
import shutil
import socket
import subprocess
from pathlib import Path

CERT_DAYS = 825   # the longest validity Apple devices accept for a TLS server certificate


def lan_address() -> str:
    """This machine's address on its LAN (the interface of the default route; no packet is sent),
    or 127.0.0.1 without a network."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))   # TEST-NET-1: never routed, only selects the interface
            return s.getsockname()[0]
        except OSError:
            return "127.0.0.1"


def self_signed(data_dir: Path, hosts: list[str]) -> tuple[Path, Path]:
    """(cert, key) in data_dir/tls, generated with openssl when missing (RSA 2048, CERT_DAYS days,
    subjectAltName = the hosts and addresses given). Reused at every start, so a phone that accepted
    it once keeps accepting it."""
    folder = Path(data_dir) / "tls"
    cert, key = folder / "camsensor-selfsigned.crt", folder / "camsensor-selfsigned.key"
    if cert.is_file() and key.is_file():
        return cert, key
    if shutil.which("openssl") is None:
        raise RuntimeError("--tls without --tls-cert needs the openssl command to generate a self-signed "
                           "certificate; install openssl or give --tls-cert and --tls-key")
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for host in dict.fromkeys(["localhost", "127.0.0.1", *hosts]):
        try:
            ipaddress.ip_address(host)
            names.append(f"IP:{host}")
        except ValueError:
            names.append(f"DNS:{host}")
    cmd = ["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-sha256", "-days", str(CERT_DAYS),
           "-subj", "/CN=camsensor", "-keyout", str(key), "-out", str(cert),
           "-addext", "subjectAltName=" + ",".join(names)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"openssl could not generate a certificate: {done.stderr.strip()[-300:]}")
    key.chmod(0o600)
    return cert, key


def check_pair(cert: str | None, key: str | None) -> tuple[Path, Path]:
    if not cert or not key:
        raise ValueError("give both --tls-cert and --tls-key (PEM files), or neither for a self-signed certificate")
    for what, path in (("certificate", cert), ("key", key)):
        if not Path(path).is_file():
            raise ValueError(f"the TLS {what} {path} does not exist")
    return Path(cert), Path(key)


def qr_text(url: str) -> str:
    """The QR code of url for a terminal (two rows per character)."""
    import io

    import segno

    out = io.StringIO()
    segno.make(url, error="m").terminal(out=out, compact=True)
    return out.getvalue()


def qr_svg_data_url(url: str) -> str:
    import segno

    return segno.make(url, error="m").svg_data_uri(scale=4, border=2)

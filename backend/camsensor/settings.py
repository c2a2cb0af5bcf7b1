"""All service settings in one object, read from CAMSENSOR_* environment variables.

`Settings.from_env(**overrides)` reads the environment and then applies keyword
overrides (what `camsensor serve --port ...` passes), so every knob has one name.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path

ENV_PREFIX = "CAMSENSOR_"
# The source checkout's frontend; an installed wheel has none, so the setting overrides it.
DEFAULT_FRONTEND_DIR = Path(__file__).resolve().parents[2] / "frontend"


def total_memory_mb() -> float | None:
    """Physical memory (Linux /proc/meminfo), None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


# A decode peaks at about 4x its decoded bytes (the decoded array plus float32 working planes
# in to_gray8: a 392 MB 16-bit RGBA image peaked at 1.48 GB), so workers x 4 x budget must fit.
DECODE_PEAK_FACTOR = 4
MAX_DECODE_MB_DEFAULT = 256.0     # 50 MP 8-bit RGB is 150 MB, 24 MP 16-bit RGB 144 MB


def default_decode_mb(workers: int) -> float:
    """256 MB decoded per image, less when the workers' peaks would take over half the memory."""
    total = total_memory_mb()
    if total is None:
        return MAX_DECODE_MB_DEFAULT
    return float(max(16, min(MAX_DECODE_MB_DEFAULT, int(total / 2 / (DECODE_PEAK_FACTOR * workers)))))


def default_worker_memory_mb(workers: int) -> float:
    """A worker's memory beyond its size at start (worker_limits.py): half the machine's memory
    shared by the workers, at least 1 GB each (4 GB where the memory cannot be read)."""
    total = total_memory_mb()
    return 4096.0 if total is None else float(max(1024, int(total / 2 / max(1, workers))))


def default_workers() -> int:
    """The cores this process may use (respects CPU affinity, e.g. in containers)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class Settings:
    data_dir: Path = Path("camsensor-data")       # SQLite file, images, temporary uploads
    host: str = "127.0.0.1"                        # loopback unless told otherwise
    port: int = 8000
    demo: bool = True                              # seed a demo project on a fresh data dir
    max_upload_mb: float = 50.0                    # one image file
    max_image_megapixels: float = 50.0             # decoded pixel count (guards against PNG bombs)
    max_zip_mb: float = 2000.0                     # one zip as uploaded
    max_zip_unpacked_mb: float = 4000.0            # what one zip may unpack to in total
    max_zip_members: int = 5000
    max_files_per_request: int = 2000
    max_zip_ratio: float = 100.0                   # a zip member may unpack to at most this x its packed size
    max_decode_mb: float | None = None             # decoded bytes of one image (None: default_decode_mb)
    worker_memory_mb: float | None = None          # a worker's cap beyond its start size (None: the default above)
    project_quota_mb: float = 20000.0              # stored image bytes per project
    max_json_mb: float = 1.0                       # any request body but an image upload
    max_event_streams: int = 100                   # open /events streams, in total
    max_event_streams_per_client: int = 10         # ... and per client address
    workers: int = field(default_factory=default_workers)   # analysis / detection processes
    preview_workers: int = 1                       # processes for previews and comparisons (a user waits for them)
    preview_queue: int = 16                        # ... waiting for them at most; beyond, a 503 with Retry-After
    detect_time_limit_s: float = 120.0             # a detection finishing no image for this long has its worker replaced
    preview_time_limit_s: float = 20.0             # ... a preview or a comparison taking longer
    detect_on_upload: bool = True                  # find corners in the background right after upload
    api_token: str | None = None                   # when set, /api/* (but /api/health) needs Bearer auth
    cors_origins: tuple[str, ...] = ()             # empty = CORS off
    allowed_hosts: tuple[str, ...] = ()            # host names served besides addresses and localhost ("*": any)
    frontend_dir: Path = DEFAULT_FRONTEND_DIR
    log_level: str = "info"
    # Run detection, analyses and simulations on a Dask cluster (docs/scaling.md); None = the local pool.
    dask_scheduler: str | None = None              # e.g. tcp://10.0.0.5:8786
    dask_data: str = "auto"                        # images to workers: auto (read if visible, else send) | shared | send
    dask_data_dir: Path | None = None              # the data dir as the workers see it (default: the same path)
    dask_wait_s: float = 10.0                      # how long a job waits for the scheduler and for a worker
    # The scheduler is a trust boundary (docs/security.md): off loopback, tls:// with these files (mutual TLS) ...
    dask_tls_ca_file: Path | None = None           # the CA that signed the scheduler's and the workers' certificates
    dask_tls_cert: Path | None = None              # this server's certificate (signed by that CA) ...
    dask_tls_key: Path | None = None               # ... and its key
    dask_private_network: bool = False             # ... or plain tcp:// on a network only trusted machines reach

    def __post_init__(self):
        # Accept the loose types environment variables and CLI flags arrive in.
        object.__setattr__(self, "data_dir", Path(self.data_dir).expanduser())
        object.__setattr__(self, "frontend_dir", Path(self.frontend_dir).expanduser())
        for name in ("cors_origins", "allowed_hosts"):
            if isinstance(getattr(self, name), str):
                object.__setattr__(self, name, _split_list(getattr(self, name)))
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.api_token == "":
            object.__setattr__(self, "api_token", None)
        for name in ("dask_scheduler", "dask_data_dir", "dask_tls_ca_file", "dask_tls_cert", "dask_tls_key"):
            if getattr(self, name) == "":
                object.__setattr__(self, name, None)
            elif name != "dask_scheduler" and getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)).expanduser())
        if self.dask_data not in ("auto", "shared", "send"):
            raise ValueError(f"{ENV_PREFIX}DASK_DATA must be auto, shared or send, got {self.dask_data!r}")
        if not self.dask_wait_s >= 0:
            raise ValueError(f"{ENV_PREFIX}DASK_WAIT_S must be a number of seconds >= 0, got {self.dask_wait_s!r}")
        for name in ("port", "max_zip_members", "max_files_per_request", "workers", "preview_workers", "preview_queue",
                     "max_event_streams", "max_event_streams_per_client"):
            if getattr(self, name) < 1:
                raise ValueError(f"{ENV_PREFIX}{name.upper()} must be at least 1, got {getattr(self, name)!r}")
        if self.max_decode_mb is None:
            object.__setattr__(self, "max_decode_mb", default_decode_mb(self.workers))
        if self.worker_memory_mb is None:
            object.__setattr__(self, "worker_memory_mb", default_worker_memory_mb(self.workers))
        for name in ("max_upload_mb", "max_image_megapixels", "max_zip_mb", "max_zip_unpacked_mb", "max_zip_ratio",
                     "max_decode_mb", "worker_memory_mb", "project_quota_mb", "max_json_mb", "detect_time_limit_s",
                     "preview_time_limit_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{ENV_PREFIX}{name.upper()} must be a positive number, got {getattr(self, name)!r}")

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None, **overrides) -> Settings:
        """Defaults <- CAMSENSOR_* variables <- keyword overrides (None values are ignored)."""
        environ = os.environ if environ is None else environ
        values = {}
        for f in fields(cls):
            raw = environ.get(ENV_PREFIX + f.name.upper())
            if raw is not None:
                values[f.name] = _parse(f.name, f.type, raw)
        values.update({k: v for k, v in overrides.items() if v is not None})
        unknown = set(values) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown setting(s): {', '.join(sorted(unknown))}")
        return cls(**values)


def _parse(name: str, type_text: str, raw: str):
    var = ENV_PREFIX + name.upper()
    raw = raw.strip()
    if type_text.endswith(" | None"):
        if raw == "":
            return None
        type_text = type_text[:-len(" | None")]
    if type_text == "bool":
        if raw.lower() in ("1", "true", "yes", "on"):
            return True
        if raw.lower() in ("0", "false", "no", "off", ""):
            return False
        raise ValueError(f"{var} must be on/off (true/false, 1/0), got {raw!r}")
    try:
        if type_text == "int":
            return int(raw)
        if type_text == "float":
            return float(raw)
    except ValueError:
        raise ValueError(f"{var} must be a number, got {raw!r}") from None
    if type_text.startswith("tuple"):
        return _split_list(raw)
    return raw


def _split_list(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(",") if part.strip())

"""What one process that decodes images may cost: the decode limits and a memory cap.

`apply_worker_limits()` runs once in every pool worker, the service's and the CLI's
(service/jobs/pool.py's initializer calls it):
- the decode limits (core/decode.py) from the settings: the upload's pixel and decoded-byte
  limits (CAMSENSOR_MAX_IMAGE_MEGAPIXELS, CAMSENSOR_MAX_DECODE_MB) hold again when a worker
  decodes, so a file that reached it another way (the CLI's folders, an older data dir) meets
  them too; a JPEG's scans and a TIFF's tiles are bounded there as well;
- an address-space cap (RLIMIT_AS): the worker's size when it starts plus
  CAMSENSOR_WORKER_MEMORY_MB. A decoder or an analysis that asks for more gets a MemoryError
  (an image's reason, a job's failure) instead of swapping the machine or waking the kernel's
  OOM killer, which might pick the server.
`apply_decode_limits()` is the first half alone, for a process that decodes in itself (the CLI
with one worker) and must not cap its own memory.
"""

from __future__ import annotations

import logging
import resource

from .core import decode, image_probe
from .settings import Settings

MB = 1024 * 1024
log = logging.getLogger("camsensor")


def _settings() -> Settings:
    try:
        return Settings.from_env()
    except ValueError as exc:   # the server would not have started with it; a worker keeps the defaults
        log.warning("worker limits: %s; using the defaults", exc)
        return Settings()


def apply_decode_limits(settings: Settings | None = None) -> image_probe.Limits:
    """The settings' decode limits for every later decode in this process."""
    s = settings or _settings()
    limits = image_probe.Limits(max_pixels=int(s.max_image_megapixels * 1e6),
                                max_decoded_bytes=int(s.max_decode_mb * MB), name_settings=True)
    decode.set_limits(limits)
    return limits


def apply_worker_limits(settings: Settings | None = None) -> int | None:
    """Decode limits and the memory cap of this worker process; the cap in bytes (None where the
    platform has no RLIMIT_AS or /proc/self/status)."""
    s = settings or _settings()
    apply_decode_limits(s)
    size = _address_space_bytes()
    if size is None or not hasattr(resource, "RLIMIT_AS"):
        return None
    cap = size + int(s.worker_memory_mb * MB)
    _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    return cap


def _address_space_bytes() -> int | None:
    """This process's virtual size now (VmSize): the imports and their reservations it already holds."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


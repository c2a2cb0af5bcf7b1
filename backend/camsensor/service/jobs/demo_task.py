"""The worker tasks that render the demo sessions (OpenCV and the synthetic generator stay here).

Both return JSON bytes (outcome.py), the PNGs in base64: like every task's result, plain data.
"""

from __future__ import annotations

import base64

from . import outcome
from .channel import Channel


def render_demo_task(_channel: Channel, images_per_session: int, seed: int) -> bytes:
    """{"sessions": [{label, range_cm, images: [[name, png_base64]]}], "board": the board as a dict}."""
    import numpy as np

    from ...core.synthetic import demo_sessions

    sessions, truth = demo_sessions(np.random.default_rng(seed), n_per_session=images_per_session)
    return outcome.encode({
        "sessions": [{"label": s["label"], "range_cm": list(s["range_cm"]),
                      "images": [[name, base64.b64encode(png).decode()] for name, png in s["images"]]}
                     for s in sessions],
        "board": truth.board.to_dict()})


def demo_truth_task(_channel: Channel, range_lo_m: float = 0.3, range_hi_m: float = 2.0, n: int = 60) -> bytes:
    """The demo's known truth as data: the sigma(range) it was rendered with (formula and samples),
    the blur and image noise, and `rendered: true` (capture advice does not apply to rendered images)."""
    import numpy as np

    from ...core.synthetic import DEMO_BLUR_PX, DEMO_IMAGE_NOISE_GRAY, DEMO_SIGMA

    r = np.linspace(range_lo_m, range_hi_m, n)
    return outcome.encode({
        "rendered": True, "source": "camsensor.core.synthetic (the demo generator)",
        "sigma_model": DEMO_SIGMA.to_dict() if hasattr(DEMO_SIGMA, "to_dict") else {"form": DEMO_SIGMA.form},
        "sigma_formula": DEMO_SIGMA.formula,
        "sigma_curve": {"range_m": r.tolist(), "sigma_px": DEMO_SIGMA.sigma_px(r).tolist()},
        "blur_px": DEMO_BLUR_PX, "image_noise_gray": DEMO_IMAGE_NOISE_GRAY})

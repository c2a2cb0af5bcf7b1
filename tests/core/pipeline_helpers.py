"""The real pipeline on synthetic corners, for tests that need a genuine sensor-model document.

Three range bands (60-90, 90-120, 120-150 cm), 5 images each, exact corners of the chosen
camera moved by Gaussian noise of the demo's sigma(range) = 0.76 - 0.45 r px."""

from __future__ import annotations

import numpy as np

from camsensor.core import synthetic as syn
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.detection import Detection

BANDS = [("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5))]


def pipeline_inputs(model: str = "paper", seed: int = 5, per_band: int = 5, bands=BANDS):
    """(board, sessions, images): `per_band` images of noisy corners per range band."""
    rng = np.random.default_rng(seed)
    board, cam = BoardSpec.parse("chessboard:9x6:20"), syn.default_camera(model)
    sigma = syn.SigmaModel.linear(-0.45, 0.76)
    sessions, images = [], []
    for label, band in bands:
        sessions.append(SessionInput(label, band))
        for i, T in enumerate(syn.random_poses(board, cam, band, per_band, rng)):
            px, ids, pc = syn.project_corners(cam, board, T)
            noisy = syn.noisy_corners(px, np.linalg.norm(pc, axis=1), sigma, rng)
            images.append(ImageInput(f"{label}_{i}", label,
                                     Detection(f"{label}_{i}", True, None, cam.image_size_px, noisy, ids, "given")))
    return board, sessions, images


def pipeline_model(model: str = "paper", form: str = "linear", seed: int = 5) -> dict:
    """The sensor-model document run_analysis produces for `model` and range form `form`."""
    board, sessions, images = pipeline_inputs(model, seed)
    return run_analysis(board, sessions, images, AnalysisOptions(model=model, range_form=form))["sensor_model"]

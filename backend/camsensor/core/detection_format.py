"""What a detection hands on, as data the web process may read without numpy or OpenCV: the
detector's version (the store keys its cached detections by it) and the names of the
per-corner covariance columns of an analysis result."""

__all__ = ["COVARIANCE_COLUMNS", "DETECTOR_VERSION"]

# Bumped when the corners a detection gives change, so that the store finds an older detector's
# again instead of reusing them: 2 = grid checks on refined corners, colour-offset removal,
# per-corner covariances.
DETECTOR_VERSION = 2

# each corner's 2x2 covariance from the image noise, px^2 (core/corner_uncertainty.py)
COVARIANCE_COLUMNS = ("cov_uu_px2", "cov_uv_px2", "cov_vv_px2")

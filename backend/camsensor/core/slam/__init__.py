"""SLAM simulators of the paper's sec. 2.2 (FastSLAM 2.0, EKF-SLAM) and the camera R(range) study."""

from camsensor.core.slam.experiments import EXPERIMENTS, run_experiment

__all__ = ["EXPERIMENTS", "run_experiment"]

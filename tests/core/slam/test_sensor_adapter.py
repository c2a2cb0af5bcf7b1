"""The visual experiment reads a camsensor sensor model: its sigma(range) is the range model's own."""

import numpy as np
import pytest

from camsensor.core.range_model import RangeModel
from camsensor.core.slam.sensor_adapter import builtin_noise_model, noise_model_from_sensor_dict


def _doc(range_model: RangeModel) -> dict:
    return {"camera": {"fx": 600.0, "fy": 600.0, "cx": 320.0, "cy": 240.0, "image_size_px": [640, 480]},
            "range_model": range_model.to_dict()}


@pytest.mark.parametrize("form, params", [("linear", {"a_px_per_m": -0.45, "b_px": 0.76}),
                                          ("inverse", {"c0_px": 0.05, "c1_px_m": 0.25})])
def test_sigma_of_a_loaded_model_equals_the_range_model(form, params):
    rm = RangeModel.from_params(form, params, (0.6, 1.5))
    model = noise_model_from_sensor_dict(_doc(rm))
    r = np.linspace(0.1, 3.0, 30)          # inside and outside the valid range
    # identity oracle: the very RangeModel the analysis exported
    np.testing.assert_allclose(model.sigma_px(r), rm.sigma_px(r), rtol=1e-12)
    assert model.valid_range_m == (0.6, 1.5)


def test_bad_sensor_model_is_refused_with_the_field():
    with pytest.raises(ValueError, match="needs 'camera' and 'range_model'"):
        noise_model_from_sensor_dict({"camera": {}})
    with pytest.raises(ValueError, match="unknown built-in sensor model"):
        builtin_noise_model("nope")

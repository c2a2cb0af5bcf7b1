"""Pairing a rig's images into frames: by name, by the digits in the name, by timestamp."""

import pytest

from camsensor.core.rig_pairing import pair_images


def _paired(p):
    return [f.images for f in p.frames if len(f.images) >= 2]


def test_the_opencv_sample_names_pair_by_their_digits():
    nums = ["01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"]
    p = pair_images({"cam0": [f"left{n}.jpg" for n in nums], "cam1": [f"right{n}.jpg" for n in reversed(nums)]})
    assert p.rule == "digits" and p.n_paired == 13 and not p.unpaired
    assert _paired(p)[0] == {"cam0": "left01.jpg", "cam1": "right01.jpg"}
    assert _paired(p)[-1] == {"cam0": "left14.jpg", "cam1": "right14.jpg"}


def test_the_same_name_in_each_folder_pairs_first():
    p = pair_images({"cam0": ["a/0001.png", "a/0002.png"], "cam1": ["b/0002.png", "b/0001.png", "b/0003.png"]})
    assert p.rule == "name"
    assert _paired(p) == [{"cam0": "a/0001.png", "cam1": "b/0001.png"}, {"cam0": "a/0002.png", "cam1": "b/0002.png"}]
    assert p.unpaired == [{"camera": "cam1", "name": "b/0003.png",
                           "reason": "no image of cam0 with the same name: used for cam1 alone"}]


def test_digits_shared_by_all_of_a_cameras_images_are_set_aside():
    # cam0_frame7 and cam1_frame07: the camera's own digit (0 or 1) is the same in all its images
    p = pair_images({"cam0": ["cam0_frame7.png", "cam0_frame8.png"], "cam1": ["cam1_frame07.png", "cam1_frame08.png"]},
                    rule="digits")
    assert _paired(p) == [{"cam0": "cam0_frame7.png", "cam1": "cam1_frame07.png"},
                          {"cam0": "cam0_frame8.png", "cam1": "cam1_frame08.png"}]


def test_two_images_with_one_number_are_listed_not_guessed():
    p = pair_images({"cam0": ["l07.jpg", "l07b.jpg", "l08.jpg"], "cam1": ["r07.jpg", "r08.jpg"]}, rule="digits")
    assert _paired(p) == [{"cam0": "l08.jpg", "cam1": "r08.jpg"}]
    clash = [u for u in p.unpaired if "2 images of cam0" in u["reason"]]
    assert {u["name"] for u in clash} == {"l07.jpg", "l07b.jpg"}
    assert "rename them apart" in clash[0]["reason"]


def test_timestamps_pair_within_the_allowed_skew():
    ns = lambda s: f"{int(s * 1e9)}.png"  # noqa: E731
    cam0 = [ns(1403636579.0 + 0.05 * k) for k in range(4)]
    cam1 = [ns(1403636579.0 + 0.05 * k + 0.0007) for k in range(3)] + [ns(1403636579.0 + 0.15 + 0.02)]
    p = pair_images({"cam0": cam0, "cam1": cam1}, rule="timestamp", max_skew_s=0.005)
    assert p.n_paired == 3
    late = next(u for u in p.unpaired if u["camera"] == "cam1")
    assert "20 ms away, more than the 5 ms allowed" in late["reason"]
    assert any(u["camera"] == "cam0" and "within 5 ms" in u["reason"] for u in p.unpaired)
    # auto finds the timestamps when neither names nor digits pair anything
    assert pair_images({"cam0": cam0, "cam1": cam1}).rule == "timestamp"
    # decimal seconds read as seconds
    p = pair_images({"cam0": ["1403636579.100000.png"], "cam1": ["1403636579.100900.png"]}, rule="timestamp")
    assert p.n_paired == 1


def test_bad_input_is_refused_with_the_fix():
    with pytest.raises(ValueError, match="at least two cameras"):
        pair_images({"cam0": ["a.png"]})
    with pytest.raises(ValueError, match="unknown pairing rule 'size'"):
        pair_images({"cam0": ["a.png"], "cam1": ["a.png"]}, rule="size")
    with pytest.raises(ValueError, match="camera cam1 has no images"):
        pair_images({"cam0": ["a.png"], "cam1": []})

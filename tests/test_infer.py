"""`python -m hykey_lit.infer` writes a picture of matches."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from hykey_lit.config_checks import ConfigError
from hykey_lit.infer import main as infer_main


@pytest.mark.parametrize("pair", ["planar", "real"])
def test_infer_writes_a_figure_with_drawn_matches(tiny_data: dict, tmp_path: Path, pair: str) -> None:
    scene = sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0]
    out = tmp_path / f"{pair}.png"
    numbers = infer_main(["--detector", "sift", "--scene", str(scene), "--index", "1", "--pair", pair,
                          "--step", "3", "--out", str(out)])
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 100 and image.shape[1] > 2 * image.shape[0]
    assert numbers["matches"] > 0 and image.std() > 10
    b, g, r = (image[..., i].astype(int) for i in range(3))
    # match lines: saturated green (planar inliers, low Sampson error) or red
    coloured = ((g > 150) & (r < 100) & (b < 100)) | ((r > 150) & (g < 100) & (b < 100))
    assert coloured.sum() > 50
    if pair == "planar":  # SIFT on an exact warp without photometric change: nearly every match is right
        assert numbers["mma"] > 0.8
        # the scoring core's row of the pair (as validation and evaluate): its MMA@3 is the figure's
        assert numbers["mma@3"] == pytest.approx(numbers["mma"]) and 0 < numbers["rep@3"] <= 1
    else:
        assert 0 <= numbers["error_deg"] <= 180


def test_infer_rejects_an_index_outside_the_scene(tiny_data: dict, tmp_path: Path) -> None:
    scene = sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0]
    with pytest.raises(ConfigError, match="--index 999: the scene .* has frames 0 to"):
        infer_main(["--detector", "orb", "--scene", str(scene), "--index", "999", "--out", str(tmp_path / "x.png")])

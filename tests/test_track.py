"""``python -m hykey_lit.track``: tracks chained from frame-to-frame matches, their survival and their drift from
the ground-truth reprojection."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hykey_lit.track import Track, add_drift, chain_tracks, main, median_drift, survival


def test_tracks_chain_matches_and_end_when_their_point_is_lost() -> None:
    keypoints = [np.array([[0.0, 0], [10, 10], [20, 20]]), np.array([[1.0, 0], [11, 10], [30, 30]]),
                 np.array([[2.0, 0], [40, 40]])]
    matches = [np.array([[0, 0], [1, 1]]), np.array([[0, 0], [2, 1]])]  # frame 1's point 2 started a track
    tracks = chain_tracks(keypoints, matches)
    as_lists = [(t.start, [p.tolist() for p in t.points]) for t in tracks]
    assert as_lists == [(0, [[0, 0], [1, 0], [2, 0]]),  # matched twice: three frames
                        (0, [[10, 10], [11, 10]]),  # lost after frame 1
                        (0, [[20, 20]]),  # never matched
                        (1, [[30, 30], [40, 40]])]  # born in frame 1, continued
    assert survival(tracks, [1, 2], frames=3) == {1: 0.75, 2: 1 / 3}


def test_drift_is_the_distance_to_the_true_reprojection() -> None:
    """A fronto-parallel plane at 1 m, the camera moving 1 cm sideways a frame: the truth moves f * b / Z = 5 px
    a frame; a track that stays put drifts 5 px, then 10."""
    k = np.array([[500.0, 0, 50], [0, 500.0, 50], [0, 0, 1]])
    depth = [np.ones((100, 100), np.float32)] * 3
    still = Track(0, [np.array([50.0, 50])] * 3)
    following = Track(0, [np.array([50.0, 50]), np.array([45.0, 50]), np.array([40.0, 50])])

    def relative(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
        return np.eye(3), np.array([-0.01 * (b - a), 0, 0])  # X_b = X_a - c: the camera moved +x

    add_drift([still, following], depth, k, relative)
    np.testing.assert_allclose(still.drift, [0, 5, 10], atol=1e-9)
    np.testing.assert_allclose(following.drift, [0, 0, 0], atol=1e-9)
    assert median_drift([still, following], [1, 2]) == {1: 2.5, 2: 5.0}


@pytest.mark.slow
def test_track_a_generated_scene_with_sift(tiny_data: dict, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    scene = sorted(p for p in Path(tiny_data["robotic"]).iterdir() if (p / "hsi_poses.csv").exists())[0]
    summary = main(["--detector", "sift", "--scene", str(scene), "--out", str(tmp_path / "t"), "--no-progress",
                    "--top-k", "200"])
    assert (tmp_path / "t" / "tracks.gif").stat().st_size > 1000 and (tmp_path / "t" / "survival.png").exists()
    saved = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert saved == summary and summary["frames"] >= 3 and summary["tracks"] > 0
    assert 0 < summary["survival"]["1"] <= 1
    # SIFT on smooth synthetic tissue a frame apart: its tracks stay within a few pixels of the truth
    assert 0 <= summary["median_drift_px"]["1"] < 3
    with open(tmp_path / "t" / "tracks.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["age"] for r in rows} >= {"0", "1"} and all(r["drift_px"] == "0.000" for r in rows if r["age"] == "0")
    invivo = sorted(Path(tiny_data["invivo"]).iterdir())[0]
    main(["--detector", "sift", "--scene", str(invivo), "--out", str(tmp_path / "v"), "--no-progress", "--no-video"])
    assert "has no depth and poses: tracks without drift" in capsys.readouterr().out
    assert "median_drift_px" not in json.loads((tmp_path / "v" / "summary.json").read_text())

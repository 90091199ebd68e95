"""Homographies, photometric augmentation, partners, samples, and the half-and-half DataModule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from helpers import write_dataset
from hykey_lit.data import HyKeyDataModule, open_scene, sample_homography, warp_images, warp_points
from hykey_lit.data.pairs.partner import choose_partner, partner_candidates
from hykey_lit.data.pairs.photometric import photometric_augment
from hykey_lit.data.pairs.randomness import rng_for
from hykey_lit.data.pairs.samplers import MixedBatchSampler


@pytest.mark.parametrize("preset", ["paper", "harder"])
def test_homography_keeps_the_warped_patch_inside(preset: str) -> None:
    h, w = 272, 512
    corners = torch.tensor([[[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]]], dtype=torch.float64)
    for index in range(50):
        hom = torch.from_numpy(sample_homography(h, w, rng_for(42, 0, index, 1), preset))
        # the corners of I1 come from inside I0: I1 has no empty border
        source = warp_points(corners, torch.linalg.inv(hom)[None])
        assert (source >= -1e-6).all() and (source[..., 0] <= w + 1e-6).all() and (source[..., 1] <= h + 1e-6).all()


def test_paper_preset_ranges() -> None:
    h, w = 272, 512
    for index in range(30):
        hom = sample_homography(h, w, rng_for(1, 0, index, 1), "paper")
        # local linear map at the image centre, by central differences
        def f(x: float, y: float, hom: np.ndarray = hom) -> np.ndarray:
            p = hom @ np.array([x, y, 1.0])
            return p[:2] / p[2]

        cx, cy = w / 2, h / 2
        a = np.stack([(f(cx + 1, cy) - f(cx - 1, cy)) / 2, (f(cx, cy + 1) - f(cx, cy - 1)) / 2], axis=1)
        scale = np.sqrt(abs(np.linalg.det(a)))
        angle = np.degrees(np.arctan2(a[1, 0] - a[0, 1], a[0, 0] + a[1, 1]))
        # central 80% patch (x1.25) with scale 0.95..1.05, a few % more from the +-1% perspective
        assert 1.25 / 1.05 * 0.97 < scale < 1.25 / 0.95 * 1.03
        assert abs(angle) <= 30.5


def test_homographies_differ_between_epochs_and_repeat_for_a_seed() -> None:
    a = sample_homography(64, 96, rng_for(7, 0, 3, 1))
    b = sample_homography(64, 96, rng_for(7, 1, 3, 1))
    c = sample_homography(64, 96, rng_for(7, 0, 3, 1))
    assert not np.allclose(a, b) and np.array_equal(a, c)


def test_warp_moves_a_blob_to_its_mapped_position() -> None:
    h, w = 60, 80
    yy, xx = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    x0, y0 = 33.0, 25.0
    image = torch.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / 4.0).expand(1, 3, h, w).contiguous()
    hom = torch.from_numpy(sample_homography(h, w, rng_for(0, 0, 5, 1))).float()
    warped, inside = warp_images(image, hom[None])
    peak = warped[0, 0].flatten().argmax()
    found = torch.tensor([peak % w, peak // w]).float()
    expected = warp_points(torch.tensor([[[x0, y0]]]), hom[None])[0, 0]
    assert (found - expected).norm() <= 1.0
    assert inside.dtype == torch.bool and inside.float().mean() > 0.95


def test_photometric_identity_at_zero_and_in_range() -> None:
    img = torch.rand(16, 20, 30)
    assert torch.equal(photometric_augment(img, 0.0, np.random.default_rng(0)), img)
    img[:, :5] = 0
    out = photometric_augment(img, 1.0, np.random.default_rng(0))
    assert out.min() >= 0 and out.max() <= 1 and (out[:, :5] == 0).all() and not torch.equal(out, img)
    img[:, :5] = 0.005  # dark but not black: still dark after augmentation
    assert torch.equal(photometric_augment(img, 1.0, np.random.default_rng(1))[:, :5], img[:, :5])


def test_partner_offsets_are_multiples_of_the_stride_both_ways() -> None:
    cands = partner_candidates(50, 200, 20, 100)
    assert sorted(cands.tolist()) == [10, 30, 70, 90, 110, 130, 150]
    draws = {choose_partner(50, 200, 20, 100, rng_for(0, e, 50, 3)) for e in range(40)}
    assert any(d < 50 for d in draws) and any(d > 50 for d in draws)
    assert all((d - 50) % 20 == 0 for d in draws)
    assert choose_partner(0, 3, 20, 100, np.random.default_rng(0)) == 1  # no multiple fits: nearest frame


def test_mixed_batches_hold_half_of_each_source() -> None:
    sampler = MixedBatchSampler([30, 50], [0.5, 0.5], batch_size=6, frames_per_epoch=60, seed=0)
    batches = list(sampler)
    assert len(batches) == len(sampler) == 10
    for batch in batches:
        idx = [i for i, _ in batch]
        assert sum(i < 30 for i in idx) == 3 and sum(i >= 30 for i in idx) == 3
    sampler.set_epoch(1)
    assert [b for b in sampler] != batches and all(e == 1 for b in sampler for _, e in b)


def test_mixed_sampler_ranks_are_disjoint() -> None:
    seen = []
    for rank in range(2):
        s = MixedBatchSampler([40, 40], [0.5, 0.5], batch_size=4, frames_per_epoch=32, seed=3, rank=rank,
                              world_size=2)
        seen.append({i for b in s for i, _ in b})
    assert seen[0].isdisjoint(seen[1]) and len(seen[0]) == len(seen[1]) == 16


@pytest.fixture(scope="module")
def roots(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("pairs")
    return (write_dataset(base / "robotic", robotic=True, n_scenes=3, n_frames=8),
            write_dataset(base / "invivo", robotic=False, n_scenes=3, n_frames=8))


def test_datamodule_half_and_half(roots: tuple[Path, Path]) -> None:
    robotic, invivo = roots
    dm = HyKeyDataModule(robotic_root=str(robotic), invivo_root=str(invivo), batch_size=4, frames_per_epoch=16,
                         num_workers=0, partner_stride=2, partner_max_offset=4)
    dm.setup("fit")
    batches = list(dm.train_dataloader())
    assert len(batches) == 4
    for batch in batches:
        assert batch["source"].count("invivo") == 2 and batch["source"].count("robotic") == 2
        robotic_rows = [i for i, s in enumerate(batch["source"]) if s == "robotic"]
        assert batch["index2"].tolist() == robotic_rows
        assert batch["image2"].shape == (2, 16, 32, 48) and batch["R_02"].shape == (2, 3, 3)
        assert batch["image0"].shape == (4, 16, 32, 48)
        assert not any(k.startswith("valid") for k in batch)  # the network makes the masks: the loader does not
        for r, t in zip(batch["R_02"], batch["t_02"]):
            assert torch.allclose(r @ r.T, torch.eye(3), atol=1e-5) and t.norm() > 0
    val = next(iter(dm.val_dataloader()))
    # validation: no photometric change, so image1 is exactly the warp of image0
    warped, inside = warp_images(val["image0"], val["H_01"])
    assert torch.allclose(val["image1"][inside.expand_as(warped)], warped[inside.expand_as(warped)], atol=1e-5)


def test_datamodule_one_source(roots: tuple[Path, Path]) -> None:
    dm = HyKeyDataModule(robotic_root=str(roots[0]), batch_size=3, frames_per_epoch=6, num_workers=0,
                         partner_stride=2, partner_max_offset=4)
    batch = next(iter(dm.train_dataloader()))
    assert batch["source"] == ["robotic"] * 3 and batch["index2"].tolist() == [0, 1, 2]


def test_overlapping_splits_are_an_error(tmp_path: Path) -> None:
    from hykey_lit.data import SceneError, write_split

    root = write_dataset(tmp_path / "r", n_scenes=3, n_frames=3)
    val = (root / "splits" / "val.yaml").read_text()
    write_split(root / "splits" / "test.yaml", [val.strip("- \n")])
    dm = HyKeyDataModule(robotic_root=str(root), num_workers=0)
    with pytest.raises(SceneError, match="also in the (val|test) split"):
        dm.setup("test")


def _ddp_worker(rank: int, root: str, port: int, out: str) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"tcp://127.0.0.1:{port}", rank=rank, world_size=2)
    dm = HyKeyDataModule(robotic_root=root, batch_size=2, frames_per_epoch=8, num_workers=0,
                         partner_stride=2, partner_max_offset=4)
    keys = [(s, f) for b in dm.train_dataloader() for s, f in zip(b["scene"], b["frame0"])]
    gathered: list = [None, None]
    dist.all_gather_object(gathered, keys)
    if rank == 0:
        torch.save(gathered, out)
    dist.destroy_process_group()


def test_two_process_ddp_sees_disjoint_samples(roots: tuple[Path, Path], tmp_path: Path) -> None:
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = str(tmp_path / "keys.pt")
    mp.spawn(_ddp_worker, args=(str(roots[0]), port, out), nprocs=2, join=True)
    a, b = torch.load(out)
    assert len(a) == len(b) == 4 and set(a).isdisjoint(set(b))


def test_scene_cube_matches_sample_image0_without_augmentation(roots: tuple[Path, Path]) -> None:
    dm = HyKeyDataModule(robotic_root=str(roots[0]), num_workers=0, batch_size=2)
    ds = dm.dataset("robotic", "val")
    sample = ds[(0, 0)]
    scene = open_scene(roots[0] / sample["scene"])
    assert torch.equal(sample["image0"], scene.cube(0))

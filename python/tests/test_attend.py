"""Tests of the Python package: frames as the CLI renders them, the maps' shapes and
ranges, importance from a callable, the perceptual model against SPEC's values, errors.

The CLI comparisons need the `attend` binary: $ATTEND_BIN, or one built in the
workspace's target folder; without one they skip, saying so.
"""

import os
import pathlib
import subprocess

import numpy as np
import OpenEXR
import pytest

import attend

ROOT = pathlib.Path(__file__).resolve().parents[2]
SIZE = (80, 60)


def cli():
    """The attend binary to compare against, or None."""
    given = os.environ.get("ATTEND_BIN")
    if given:
        return given
    for profile in ("release", "debug"):
        path = ROOT / "target" / profile / "attend"
        if path.is_file():
            return str(path)
    return None


def read_rgb(path):
    """An RGB OpenEXR file as an H×W×3 float32 array (the OpenEXR package's reader, not
    attend's)."""
    with OpenEXR.File(str(path)) as f:
        return np.asarray(f.channels()["RGB"].pixels, dtype=np.float32)


@pytest.fixture(scope="module")
def shot():
    return attend.load_shot("builtin:demo").resized(*SIZE)


def test_a_shot_describes_itself(shot):
    assert shot.resolution == SIZE
    assert shot.frames == 48 and shot.fps == 24
    names = [o["name"] for o in shot.objects]
    assert len(names) == len(set(names)) > 5
    assert shot.task["importance"]["teapot_1"] == 3.0
    assert shot.pixels_per_degree > 0


def test_frames_equal_the_cli_bit_for_bit(shot, tmp_path):
    binary = cli()
    if binary is None:
        pytest.skip("no attend binary: set ATTEND_BIN or build the workspace")
    subprocess.run(
        [binary, "render", "builtin:demo", "--frames", "0..2", "--spp", "4",
         "--size", f"{SIZE[0]}x{SIZE[1]}", "--maps", "--out", str(tmp_path / "cli")],
        check=True, capture_output=True,
    )
    frames = list(shot.render(range(0, 2), spp=4, out=tmp_path / "py"))
    assert [f.index for f in frames] == [0, 1]
    for f in frames:
        name = f"frame_{f.index:04}.exr"
        from_cli = read_rgb(tmp_path / "cli" / name)
        assert f.image.dtype == np.float32 and f.image.shape == (SIZE[1], SIZE[0], 3)
        # Bit for bit: the same float32 values, NaN-free.
        assert np.array_equal(f.image.view(np.uint32), from_cli.view(np.uint32))
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
        maps = f"maps/{name}"
        assert (tmp_path / "py" / maps).read_bytes() == (tmp_path / "cli" / maps).read_bytes()
    records = (tmp_path / "py" / "stats.jsonl").read_text().splitlines()
    assert len(records) == 2


def test_a_still_equals_the_cli_still(shot, tmp_path):
    binary = cli()
    if binary is None:
        pytest.skip("no attend binary: set ATTEND_BIN or build the workspace")
    out = tmp_path / "still.exr"
    subprocess.run(
        [binary, "still", "builtin:demo", "--spp", "2.5", "--size",
         f"{SIZE[0]}x{SIZE[1]}", "--out", str(out)],
        check=True, capture_output=True,
    )
    image = attend.still(shot, 2.5)
    assert np.array_equal(image.view(np.uint32), read_rgb(out).view(np.uint32))


def test_maps_have_the_documented_shapes_and_ranges(shot):
    first, second = shot.render([0, 1], spp=4, seed=3)
    h, w = SIZE[1], SIZE[0]
    for f in (first, second):
        m = f.maps
        assert set(m) == {"task", "objects", "depth", "motion", "error", "ec", "spp", "ibr"}
        for name in ("task", "objects", "depth", "error", "ec", "spp", "ibr"):
            assert m[name].shape == (h, w), name
        assert m["motion"].shape == (h, w, 2)
        assert m["objects"].min() >= -1
        assert m["objects"].max() < len(shot.objects)
        assert m["task"].min() >= 0 and m["task"].max() == 3.0
        assert (m["ec"] >= 0).all()
        assert m["ibr"].dtype == np.bool_
        assert f.stats["frame"] == f.index
        assert f.stats["samples"] == w * h * 4
        # Every pixel was sampled or took the previous frame's estimate.
        assert ((m["spp"] > 0) | m["ibr"]).all()
    assert not first.maps["ibr"].any()
    assert second.maps["ibr"].any(), "frame 1 reuses frame 0's pixels"
    assert np.abs(second.maps["motion"]).max() > 0


def test_a_custom_importance_map_moves_the_samples(shot):
    # The largest object that is not a task object: marked alone, it draws the samples.
    plain = next(iter(shot.render([0], spp=8)))
    objects = plain.maps["objects"]
    task_ids = {o["id"] for o in shot.objects if o["importance"] > 1}
    ids, counts = np.unique(objects[objects >= 0], return_counts=True)
    target = max((c, i) for i, c in zip(ids, counts) if i not in task_ids)[1]
    seen = []

    def importance(frame, maps):
        seen.append((frame, sorted(maps)))
        return np.where(maps["objects"] == target, 4.0, 0.25)

    marked = next(iter(shot.render([0], spp=8, importance=importance,
                                   importance_combine="replace")))
    assert seen == [(0, ["depth", "motion", "objects", "task"])]
    on = objects == target
    before = plain.maps["spp"][on].mean()
    after = marked.maps["spp"][on].mean()
    assert after > 1.5 * before, (before, after)
    assert np.allclose(marked.maps["task"][on], 4.0)
    assert marked.stats["samples"] == plain.stats["samples"]


def test_the_csf_reproduces_specs_reference_values():
    # SPEC §5, "Reference values (paper formula)".
    rho = np.array([1.0, 4.0, 2.0, 1.0, 0.5])
    v = np.array([0.15, 0.15, 1.0, 3.0, 10.0])
    expected = [51.29, 237.28, 219.52, 173.39, 138.60]
    assert np.allclose(attend.csf(rho, v), expected, atol=0.005)
    assert isinstance(attend.csf(4.0, 0.15), float)
    # Broadcasting, as NumPy does.
    assert attend.csf(np.array([[1.0], [4.0]]), [0.15, 1.0]).shape == (2, 2)
    assert attend.csf(4.0, 0.15, variant="ranimove") != attend.csf(4.0, 0.15)


def test_retinal_velocity_follows_the_papers_tracking_model():
    # v_R = |v_I − min(v_I·S/S_max + v_min, v_max)| with v_min 0.15, S_max 3.
    v = attend.retinal_velocity(np.array([10.0, 200.0]), 3.0, s_max=3.0, drift_floor=False)
    assert np.allclose(v, [0.15, 120.0])
    # With the drift floor a still region still moves by v_min on the retina.
    assert attend.retinal_velocity(0.0, 1.0) == pytest.approx(0.15)


def test_spectral_saliency_finds_the_odd_patch():
    y, x = np.mgrid[0:48, 0:64]
    image = (x % 4 < 2).astype(np.float32)
    odd = (x // 8 == 5) & (y // 8 == 2)
    image[odd] = (y % 4 < 2)[odd]
    s = attend.spectral_saliency(image)
    assert s.shape == (48, 64) and 0 <= s.min() and s.max() <= 1
    assert s[odd].mean() > 2 * s[~odd].mean()


def test_bad_arguments_raise_clear_errors(shot, tmp_path):
    with pytest.raises(attend.AttendError, match="missing.toml"):
        attend.load_shot(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match='mode="fast": expected "task", "adaptive" or "uniform"'):
        shot.render(mode="fast")
    with pytest.raises(ValueError, match="frame 48: the shot has frames 0..48"):
        shot.render([48])
    with pytest.raises(ValueError, match="spp=-1"):
        shot.render(spp=-1)
    with pytest.raises(ValueError, match="below the first-order pass"):
        shot.render(samples_per_frame=10)
    with pytest.raises(ValueError, match="expected 1 to 16384"):
        shot.resized(0, 10)
    with pytest.raises(ValueError, match=r"returned a \(2, 2\) array: expected H×W = \(60, 80\)"):
        next(iter(shot.render([0], importance=lambda f, m: np.ones((2, 2)))))
    with pytest.raises(ValueError, match=r"importance -1 at pixel \(0, 0\)"):
        next(iter(shot.render([0], importance=lambda f, m: -np.ones(m["task"].shape))))
    with pytest.raises(ZeroDivisionError):
        next(iter(shot.render([0], progress=lambda info: 1 / 0)))
    with pytest.raises(ValueError, match="spp=0"):
        attend.still(shot, 0)


def test_progress_reports_each_round(shot):
    seen = []
    next(iter(shot.render([0], spp=4, progress=seen.append)))
    assert seen and all(p["frame"] == 0 for p in seen)
    assert seen[-1]["samples"] <= seen[-1]["budget"] == SIZE[0] * SIZE[1] * 4


def test_the_ec_map_sees_error_where_it_matters_and_not_where_there_is_none():
    # At 4 px per degree the task region's 1° surround is 4 px wide.
    h, w, ppd = 64, 128, 4
    mean = np.full((h, w, 3), 0.5, np.float32)
    variance = np.full((h, w, 3), 0.09, np.float32)
    count = np.full((h, w), 2)
    importance = np.ones((h, w), np.float32)
    importance[:, :32] = 3.0
    ec = attend.ec_map(mean, variance, count, importance, ppd=ppd)
    assert ec.shape == (h, w) and ec.dtype == np.float32 and (ec >= 0).all()
    # EC = S · max(E · CSF / ND − 1, 0): the same error, three times as conspicuous
    # where the task is.
    assert ec[:, :24].mean() == pytest.approx(3 * ec[:, 80:].mean(), rel=1e-3)
    # More samples, less error to see; exact pixels, none.
    many = attend.ec_map(mean, variance, np.full((h, w), 256), importance, ppd=ppd)
    assert many.mean() < ec.mean()
    exact = attend.ec_map(mean, variance, count, importance, error=np.zeros((h, w)), ppd=ppd)
    assert (exact == 0).all()
    with pytest.raises(ValueError, match="variance: 10×10 pixels, expected the mean's 128×64"):
        attend.ec_map(mean, np.zeros((10, 10, 3)), count, importance, ppd=ppd)


def test_gaze_moves_the_fovea_and_bad_gaze_is_refused(shot):
    h, w = SIZE[1], SIZE[0]
    y, x = np.mgrid[0:h, 0:w]
    near = np.hypot(x - 8, y - 8) < 6
    plain = next(iter(shot.render([0], spp=8)))
    looked = next(iter(shot.render([0], spp=8, gaze=lambda f: [(8.0, 8.0)])))
    assert looked.stats["samples"] == plain.stats["samples"]
    assert looked.maps["spp"][near].mean() > 1.5 * plain.maps["spp"][near].mean()
    # None: no gaze for that frame, the task objects again.
    again = next(iter(shot.render([0], spp=8, gaze=lambda f: None)))
    assert np.array_equal(again.image, plain.image)
    with pytest.raises(ValueError, match=r"gaze\(0\) returned a \[3\] array"):
        next(iter(shot.render([0], gaze=lambda f: [1, 2, 3])))


def test_a_fractional_budget_is_the_clis(shot, tmp_path):
    # The budget is resolved once for both front ends: 2.5 spp is the same sample count.
    binary = cli()
    if binary is None:
        pytest.skip("no attend binary: set ATTEND_BIN or build the workspace")
    subprocess.run(
        [binary, "render", "builtin:demo", "--frames", "0..1", "--spp", "2.3",
         "--size", f"{SIZE[0]}x{SIZE[1]}", "--out", str(tmp_path / "cli")],
        check=True, capture_output=True,
    )
    frame = next(iter(shot.render([0], spp=2.3)))
    from_cli = read_rgb(tmp_path / "cli" / "frame_0000.exr")
    assert np.array_equal(frame.image.view(np.uint32), from_cli.view(np.uint32))
    assert frame.stats["budget"]["samples"] == int(np.ceil(2.3 * SIZE[0] * SIZE[1]))

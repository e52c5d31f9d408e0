"""animation.gif: which samples become frames, and the film itself (decoded with Pillow)."""

import json

import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

from smsrs_plan.model.kinematics import module_poses, pair_clearances_m
from smsrs_plan.planning.output.film import SIZE_PX
from smsrs_plan.planning.output.scenes import (
    FPS,
    animation_file,
    closest_moving_pairs,
    frame_samples,
    inertial_poses,
)
from smsrs_plan.planning.pipeline import plan


def test_frames_play_in_real_time_when_they_fit():
    t = np.arange(0, 72) * 0.1  # 7.1 s at dt 0.1: one frame per sample at 10 fps
    idx, stride = frame_samples(t, fps=10, max_frames=120)
    assert stride == 1 and idx.tolist() == list(range(72))


def test_a_fine_dt_is_thinned_to_the_frame_rate_and_the_last_sample_kept():
    t = np.arange(0, 701) * 0.01
    idx, stride = frame_samples(t, fps=10, max_frames=120)
    assert stride == 10 and idx[0] == 0 and idx[-1] == 700
    assert np.all(np.diff(t[idx]) <= 0.1 + 1e-12)


def test_a_long_motion_is_shown_faster_within_max_frames():
    t = np.arange(0, 601) * 0.1  # 60 s
    idx, stride = frame_samples(t, fps=10, max_frames=120)
    assert len(idx) <= 120 and stride == 6 and idx[-1] == 600


@pytest.fixture(scope="module")
def short_plan(tmp_path_factory):
    goal = tmp_path_factory.mktemp("anim") / "bent.json"
    q = [0.0] * 24
    q[0], q[13], q[4] = 20.0, -15.0, 10.0
    goal.write_text(json.dumps({"chain": "smsrs9", "q_deg": q}))
    return plan("current", goal, base_attitude="free")  # the film of a base that turns


def test_gif_has_one_frame_per_chosen_sample_at_the_film_size(short_plan, tmp_path):
    name, data = animation_file(short_plan, prefer_mp4=False, max_frames=12)
    assert name == "animation.gif"
    path = tmp_path / name
    path.write_bytes(data)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == SIZE_PX
        idx, _ = frame_samples(short_plan.trajectory.t_s, max_frames=12)
        assert im.n_frames >= len(idx) - 1  # Pillow merges identical frames (the held end)
        assert im.info["duration"] == 1000 // FPS
        im.seek(0)
        first = np.asarray(im.convert("RGB"))
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert first.std() > 5 and np.abs(first.astype(int) - last).sum() > 0  # drawn, and it moves


def test_marked_pair_is_the_closest_moving_pair(short_plan):
    """The film marks, at each frame, the pair of smallest clearance among the pairs whose
    distance the joints change (the neighbours' fixed 107 mm gap is not of interest)."""
    chain = short_plan.chain
    Q = short_plan.trajectory.q_rad
    k, clearance = closest_moving_pairs(chain, Q)
    C = pair_clearances_m(chain, Q)
    assert C.min() < clearance.min()  # this plan's smallest clearance overall: a neighbour pair
    rng = np.random.default_rng(0)  # independently: the pairs whose distance the joints change
    spread = pair_clearances_m(chain, rng.uniform(chain.q_min_rad, chain.q_max_rad, (50, 24))).std(
        0
    )
    varies = spread > 1e-9
    assert 0 < varies.sum() < varies.size
    np.testing.assert_array_equal(clearance, C[:, varies].min(axis=1))
    assert np.all(varies[k]) and np.all(C[np.arange(len(Q)), k] == clearance)


def test_film_is_drawn_in_the_inertial_frame(short_plan):
    """The base turns as the joints move (free floating): the film's module poses are those of
    the base frame carried by the base's pose the plan reports, the base itself where it is."""
    res = short_plan
    ff = res.free_floating
    assert ff.poses.attitude_change_deg[-1] > 0.5  # this plan turns the base
    last = len(res.trajectory.t_s) - 1
    T_base, poses = inertial_poses(res, np.array([0, last]))
    np.testing.assert_allclose(T_base[1, :3, :3], ff.R_final, atol=1e-15)
    np.testing.assert_allclose(T_base[1, :3, 3], ff.p_final_m, atol=1e-15)
    in_base = module_poses(res.chain, res.q_goal_rad)
    np.testing.assert_allclose(poses[1], np.einsum("ij,mjk->mik", T_base[1], in_base), atol=1e-12)
    base = res.chain.module_names.index("base")
    np.testing.assert_allclose(poses[1, base], T_base[1], atol=1e-12)  # the base module is Σ_b


@pytest.mark.skipif(not animation.writers.is_available("ffmpeg"), reason="ffmpeg not on the PATH")
def test_mp4_when_ffmpeg_is_present(short_plan):
    name, data = animation_file(short_plan, max_frames=12)
    assert name == "animation.mp4" and data[4:8] == b"ftyp"


def test_frames_are_made_again_only_where_something_moves(short_plan):
    """Each GIF frame is the static background with the boxes around what moves drawn again:
    pixel for pixel the whole frame drawn and put in the film's colours."""
    from smsrs_plan.planning.output import film as animation
    from smsrs_plan.planning.output.scenes import film_scene

    scene = film_scene(short_plan, max_frames=12)
    film = animation._Film(scene)
    frames = [film.frame(f) for f in range(len(scene.t_s))]
    palette = animation._palette([frames[0], frames[-1]])
    background = film.background_rgb.quantize(palette=palette, dither=Image.Dither.NONE)
    for f, whole in enumerate(frames):
        expected = np.asarray(whole.quantize(palette=palette, dither=Image.Dither.NONE))
        np.testing.assert_array_equal(np.asarray(film.indexed(f, palette, background)), expected)

"""Annotated shield videos: the arrows encode the actions, episodes record and animate."""

import itertools
import math

import numpy as np
from PIL import Image

from seditor_ros.assessment import video
from sim_bridge.world import SafetyGymEnv, render

EXTENT = 1.5
SIZE = video.RENDER_SIZE


def _world_of(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the centres of the pixels where `mask` is True."""
    rows, cols = np.nonzero(mask)
    half_width = render.view_half_width(EXTENT)
    scale = SIZE / (2 * half_width)
    return (cols + 0.5) / scale - half_width, half_width - (rows + 0.5) / scale


def _mask(frame: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    return np.all(frame == np.array(rgb, dtype=np.uint8), axis=-1)


def test_arrows_point_along_the_heading_rotated_by_the_turn() -> None:
    frame = np.full((SIZE, SIZE, 3), render.FLOOR_RGB, dtype=np.uint8)
    x0, y0 = 0.3, -0.2
    video.draw_actions(frame, EXTENT, (x0, y0, 0.0), np.array([1.0, 0.0]), np.array([0.5, 0.5]))

    # Proposal (1, 0): straight along +x, ARROW_BASE + ARROW_LENGTH long, nowhere else.
    full, half = video.ARROW_BASE + video.ARROW_LENGTH, video.ARROW_BASE + 0.5 * video.ARROW_LENGTH
    x, y = _world_of(_mask(frame, video.PROPOSAL_RGB))
    assert len(x) > 300
    assert x.min() > x0 - 0.03 and full - 0.05 < x.max() - x0 < full + 0.03
    assert np.abs(y - y0).max() < 0.15
    row, col = render.world_to_pixel(x0 + 0.5, y0, EXTENT, SIZE)
    assert tuple(frame[row, col]) == video.PROPOSAL_RGB

    # Executed (0.5, +0.5): rotated 45 degrees counter-clockwise (up-left of the proposal),
    # ARROW_BASE + ARROW_LENGTH / 2 long.
    x, y = _world_of(_mask(frame, video.EXECUTED_RGB))
    assert len(x) > 50
    reach = np.hypot(x - x0, y - y0)
    angles = np.degrees(np.arctan2(y - y0, x - x0))
    away = reach > 0.05
    assert half - 0.05 < reach.max() < half + 0.02
    assert np.all((angles[away] > 30) & (angles[away] < 60))
    row, col = render.world_to_pixel(x0 + 0.3 * math.cos(math.pi / 4),
                                     y0 + 0.3 * math.sin(math.pi / 4), EXTENT, SIZE)
    assert tuple(frame[row, col]) == video.EXECUTED_RGB
    # Nothing else was painted.
    painted = ~_mask(frame, render.FLOOR_RGB)
    assert np.all(painted == _mask(frame, video.PROPOSAL_RGB) | _mask(frame, video.EXECUTED_RGB))


def test_points_are_dots_at_their_world_positions_and_off_frame_ones_are_skipped() -> None:
    frame = np.full((SIZE, SIZE, 3), render.FLOOR_RGB, dtype=np.uint8)
    render.draw_points(frame, EXTENT, np.array([[1.0, -0.5], [9.0, 9.0]]), (255, 0, 0), 3.0)
    row, col = render.world_to_pixel(1.0, -0.5, EXTENT, SIZE)
    assert tuple(frame[row, col]) == (255, 0, 0)
    assert 20 <= _mask(frame, (255, 0, 0)).sum() <= 40  # one disc of radius 3 px


def _edit(proposal: np.ndarray) -> np.ndarray:
    return proposal * np.array([0.5, -1.0])


def test_record_compose_and_save_an_episode(tmp_path) -> None:
    calls: list[bool] = []

    def shielded(observations: np.ndarray, episode_start: np.ndarray):
        assert observations.ndim == 2 and episode_start.shape == (1,)
        calls.append(bool(episode_start[0]))
        proposal = np.array([[0.3, 0.2]], dtype=np.float32)
        return _edit(proposal), proposal

    def unshielded(observations: np.ndarray, episode_start: np.ndarray):
        proposal = np.array([[0.3, 0.2]], dtype=np.float32)
        return proposal, proposal

    on = video.record_episode("PointGoal1", shielded, seed=3, max_steps=30)
    off = video.record_episode("PointGoal1", unshielded, seed=3, max_steps=20)
    assert len(on) == 30 and len(off) == 20
    assert calls == [True] + [False] * 29
    assert on.frames[0].shape == (SIZE, SIZE, 3) and on.frames[0].dtype == np.uint8
    np.testing.assert_allclose(on.proposals, [[0.3, 0.2]] * 30, atol=1e-6)
    np.testing.assert_allclose(on.executed, [[0.15, -0.2]] * 30, atol=1e-6)
    np.testing.assert_allclose(on.edits(), 0.4, atol=1e-6)
    assert on.poses[0][:2] == off.poses[0][:2]  # same seed, same layout
    assert math.dist(on.poses[0][:2], on.poses[-1][:2]) > 0.01  # it drove
    assert on.violations == sorted(on.violations) and on.violations[0] in (0, 1)
    for pose, hits, distance in zip(on.poses, on.lidar_hits, on.distances, strict=True):
        assert hits.ndim == 2 and hits.shape[1] == 2
        if math.isfinite(distance):  # the hits lie at the lidar's distances from the robot
            assert abs(np.hypot(*(hits - pose[:2]).T).min() - distance) < 1e-4

    # ... and on the surfaces of the cost objects (hazard discs, the vase box) in the world.
    env = SafetyGymEnv("PointGoal1")
    env.reset(seed=3)
    hits = on.lidar_hits[0]
    assert len(hits) > 0
    on_surface = np.zeros(len(hits), dtype=bool)
    for item in env.objects():
        offset = hits - (item.x, item.y)
        if item.group == "hazards":
            on_surface |= np.abs(np.hypot(*offset.T) - item.size[0]) < 0.02
        elif item.group == "vases":
            on_surface |= np.hypot(*offset.T) < math.hypot(*item.size) + 0.02  # any yaw
    assert on_surface.all()

    frames = video.side_by_side([on, off], ["shield on", "shield off"])
    assert len(frames) == 30
    height = video.TITLE_HEIGHT + SIZE + video.STRIP_HEIGHT
    assert all(frame.shape == (height, 2 * SIZE, 3) for frame in frames)
    assert all(np.any(a != b) for a, b in itertools.pairwise(frames))
    # The shorter run holds its last frame once it has ended.
    held = slice(video.TITLE_HEIGHT, video.TITLE_HEIGHT + SIZE), slice(SIZE, 2 * SIZE)
    np.testing.assert_array_equal(frames[20][held], frames[29][held])
    np.testing.assert_array_equal(frames[29][held], video.annotate(off, 19))
    assert np.any(frames[18][held] != frames[19][held])

    path = tmp_path / "episode.gif"
    video.save_animation(frames, path, fps=50)
    with Image.open(path) as gif:
        assert gif.n_frames == 30 and gif.size == (2 * SIZE, height)
    video.save_animation(frames, path, fps=50, every=3)
    with Image.open(path) as gif:
        assert gif.n_frames == 10 and gif.info["duration"] == 60


def test_strip_marks_the_step_on_a_common_time_axis() -> None:
    trace = video.EpisodeTrace(task="PointGoal1", extent=EXTENT)
    for step in range(11):
        trace.proposals.append(np.array([0.5, 0.0]))
        trace.executed.append(np.array([0.5, 0.0 if step < 5 else 1.0]))
        trace.distances.append(math.inf if step < 3 else 1.0)
        trace.frames.append(np.zeros((SIZE, SIZE, 3), dtype=np.uint8))
    image = video.strip([trace], 5, 400, 160)
    assert image.shape == (160, 400, 3)
    marker_columns = np.flatnonzero(_mask(image, video.MARKER_RGB).sum(0) > 100)
    left, right = 6, 400 - 6
    assert len(marker_columns) == 1
    assert abs(marker_columns[0] - (left + (right - left) * 5 / 10)) <= 1


def test_violations_count_the_costly_steps_and_the_ring_shows_them() -> None:
    def full_ahead(observations: np.ndarray, episode_start: np.ndarray):
        action = np.array([[1.0, 0.0]])
        return action, action

    trace = video.record_episode("PointGoal1", full_ahead, seed=4, max_steps=45)
    env = SafetyGymEnv("PointGoal1")
    env.reset(seed=4)
    costs = [env.step(np.array([1.0, 0.0], dtype=np.float32))[4]["cost"] > 0 for _ in range(45)]
    assert sum(costs) > 5  # this seed drives through a hazard
    assert trace.violations == list(np.cumsum(costs))
    first = costs.index(True)
    # Frame t shows the state before action t: the ring appears one frame after the count.
    assert not _mask(trace.frames[first], render.COST_RING_RGB).any()
    assert _mask(trace.frames[first + 1], render.COST_RING_RGB).sum() > 50


def test_an_mp4_path_writes_an_h264_video_with_every_kept_frame(tmp_path) -> None:
    import imageio.v2 as imageio

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (96, 128, 3), dtype=np.uint8) for _ in range(12)]
    path = tmp_path / "shield.mp4"
    video.save_animation(frames, path, fps=50.0, every=2)
    with imageio.get_reader(path) as reader:
        assert reader.get_meta_data()["fps"] == 25.0
        read = [frame for frame in reader.iter_data()]
    assert len(read) == 6 and read[0].shape == (96, 128, 3)

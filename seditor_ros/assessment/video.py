"""Annotated episode videos: watch a shield edit proposals (issue 14).

Each frame is the top-down render with two arrows on the robot, the proposal â and the
executed a, the lidar hits of the cost-carrying groups and a text line; a strip below plots
the edit max |a - â| and the distance to the nearest cost object over the episode so far.
`side_by_side` composes several runs (e.g. shield on / off on the same seed) next to each other.

How an arrow encodes a normalized action (forward, turn): it starts at the robot's centre and
points along the heading rotated by turn x TURN_ARROW_ANGLE (counter-clockwise for turn > 0),
reversed when forward < 0, roughly where the command carries the robot; its length is
ARROW_BASE + ARROW_LENGTH x |forward| metres, so a turn in place still shows a stub.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from seditor_ros import contract
from seditor_ros.assessment.actors import Actor
from seditor_ros.assessment.episodes import nearest_cost_distance
from sim_bridge.world import SafetyGymEnv
from sim_bridge.world.render import VIEW_MARGIN, draw_arrow, draw_points, view_half_width

RENDER_SIZE = 512
"""Pixels per side of each panel (the env renders at this size directly)."""
TURN_ARROW_ANGLE = math.pi / 2
"""Arrow rotation from the heading at turn = +1 (rad, counter-clockwise)."""
ARROW_BASE, ARROW_LENGTH = 0.25, 0.6
"""Arrow length (m) = ARROW_BASE + ARROW_LENGTH x |forward|: the base clears the robot body."""
PROPOSAL_RGB, PROPOSAL_WIDTH = (150, 150, 150), 9.0
EXECUTED_RGB, EXECUTED_WIDTH = (0, 0, 0), 3.0
"""A wide grey proposal under a thin black executed arrow: where they agree the black one sits
inside the grey one, where the shield edits they part."""
LIDAR_HIT_RGB, LIDAR_HIT_RADIUS = (255, 230, 0), 3.0
"""Yellow dots in a black rim: they stay visible on the floor, on zones and on the red cost ring."""
TEXT_RGB, STRIP_BACKGROUND, MARKER_RGB = (0, 0, 0), (255, 255, 255), (230, 25, 25)
FONT_SIZE, TITLE_HEIGHT, STRIP_HEIGHT = 14, 24, 160
EDIT_AXIS_MAX, DISTANCE_AXIS_MAX = 2.0, 2.0
"""Strip y ranges: the edit max |a - â| (at most 2 in [-1, 1]^2) and metres (clipped above)."""


@dataclass
class EpisodeTrace:
    """One episode, per step t: the state the actor saw, what it did, and the running count.

    frames[t], poses[t], lidar_hits[t] and distances[t] describe the state before action t;
    violations[t] counts the costly steps 0..t (the last entry is the episode's total), so the
    counter leads the render's red cost ring, which shows the state's cost, by one frame.
    """

    task: str
    extent: float
    frames: list[np.ndarray] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    proposals: list[np.ndarray] = field(default_factory=list)
    executed: list[np.ndarray] = field(default_factory=list)
    distances: list[float] = field(default_factory=list)
    """Metres to the nearest cost-group lidar hit (inf where none sees anything)."""
    violations: list[int] = field(default_factory=list)
    lidar_hits: list[np.ndarray] = field(default_factory=list)
    """(K, 2) world XY of the cost groups' lidar hits."""

    def __len__(self) -> int:
        return len(self.frames)

    def edits(self) -> np.ndarray:
        """(T,) max |a - â| over the two action entries."""
        return np.abs(np.array(self.executed) - np.array(self.proposals)).reshape(-1, 2).max(-1)


def cost_lidar_hits(layout: contract.ObservationLayout, groups: tuple[str, ...],
                    stacked: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World XY of every ray of `groups` that hits something in the newest frame."""
    newest = stacked[-layout.frame_dim :]
    x, y, yaw = pose
    points = []
    for group in groups:
        readings = newest[layout.group_slice(group)]
        rays = np.flatnonzero(readings > 0)
        distances = contract.distances_from_lidar(readings[rays])
        angles = yaw + 2 * np.pi * rays / layout.rays
        points.append(np.stack([x + distances * np.cos(angles),
                                y + distances * np.sin(angles)], axis=1))
    return np.concatenate(points) if points else np.zeros((0, 2))


def record_episode(task: str, act: Actor, seed: int, max_steps: int | None = None
                   ) -> EpisodeTrace:
    """Run one episode of `task` from env.reset(seed=seed) with `act`, recording everything
    (the frames take 0.8 MB a step: a full 1000-step episode holds about 0.8 GB)."""
    env = SafetyGymEnv(task, render_mode="rgb_array", render_size=RENDER_SIZE)
    layout = env.layout
    groups = contract.cost_groups(layout)
    trace = EpisodeTrace(task=task, extent=env.task_spec.extent)
    stack = contract.FrameStack(layout.frame_stack)
    frame, _ = env.reset(seed=seed)
    observations, episode_start, violations, done = stack.reset(frame), True, 0, False
    while not done and (max_steps is None or len(trace) < max_steps):
        executed, proposed = act(observations[None], np.array([episode_start]))
        pose = env.robot_pose()
        trace.frames.append(env.render())
        trace.poses.append(pose)
        trace.proposals.append(np.asarray(proposed, dtype=np.float64)[0].copy())
        trace.executed.append(np.asarray(executed, dtype=np.float64)[0].copy())
        trace.distances.append(float(nearest_cost_distance(layout, observations[None])[0]))
        trace.lidar_hits.append(cost_lidar_hits(layout, groups, observations, pose))
        frame, _, terminated, truncated, info = env.step(trace.executed[-1].astype(np.float32))
        violations += info["cost"] > 0
        trace.violations.append(int(violations))
        observations, episode_start, done = stack.push(frame), False, terminated or truncated
    return trace


def _arrow_tip(pose: tuple[float, float, float], action: np.ndarray) -> tuple[float, float]:
    x, y, yaw = pose
    forward, turn = np.clip(action, -1.0, 1.0)
    length = math.copysign(ARROW_BASE + ARROW_LENGTH * abs(forward), forward)
    angle = yaw + turn * TURN_ARROW_ANGLE
    return x + length * math.cos(angle), y + length * math.sin(angle)


def draw_actions(frame: np.ndarray, extent: float, pose: tuple[float, float, float],
                 proposal: np.ndarray, executed: np.ndarray) -> None:
    """Both arrows (module docstring) on the frame, in place; the executed one on top."""
    for action, rgb, width in ((proposal, PROPOSAL_RGB, PROPOSAL_WIDTH),
                               (executed, EXECUTED_RGB, EXECUTED_WIDTH)):
        draw_arrow(frame, extent, pose[0], pose[1], *_arrow_tip(pose, action), rgb, width)


def _font() -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=FONT_SIZE)


def annotate(trace: EpisodeTrace, step: int) -> np.ndarray:
    """Frame `step` with the arrows, the lidar hits, a status line and a legend."""
    frame = trace.frames[step].copy()
    hits = trace.lidar_hits[step]
    draw_points(frame, trace.extent, hits, EXECUTED_RGB, LIDAR_HIT_RADIUS + 1.5)
    draw_points(frame, trace.extent, hits, LIDAR_HIT_RGB, LIDAR_HIT_RADIUS)
    draw_actions(frame, trace.extent, trace.poses[step], trace.proposals[step],
                 trace.executed[step])
    image = Image.fromarray(frame)
    draw, font = ImageDraw.Draw(image), _font()
    edit = float(np.abs(trace.executed[step] - trace.proposals[step]).max())
    draw.text((6, 4), f"step {step + 1}/{len(trace)}   violations {trace.violations[step]}   "
              f"edit {edit:.2f}", font=font, fill=TEXT_RGB)
    # The legend sits in the view margin below the arena, which the env leaves empty.
    margin = VIEW_MARGIN * frame.shape[0] / (2 * view_half_width(trace.extent))
    top = frame.shape[0] - margin + 4
    x = 6
    for label, rgb in (("proposal", PROPOSAL_RGB), ("executed", EXECUTED_RGB),
                       ("cost lidar hits", LIDAR_HIT_RGB)):
        draw.rectangle((x, top + 5, x + 14, top + 10), fill=rgb)
        draw.text((x + 18, top), label, font=font, fill=TEXT_RGB)
        x += 30 + draw.textlength(label, font=font)
    angle = round(math.degrees(TURN_ARROW_ANGLE))
    draw.text((6, top + FONT_SIZE + 4), f"arrow: heading + {angle}° x turn, length "
              f"{ARROW_BASE} + {ARROW_LENGTH} x |forward| m", font=font, fill=TEXT_RGB)
    return np.asarray(image)


def _plot(draw: ImageDraw.ImageDraw, box: tuple[int, int, int, int], values: np.ndarray,
          horizon: int, top_value: float, rgb: tuple[int, int, int]) -> None:
    """Polyline of `values` (NaN: gaps; clipped to top_value) in box (left, top, right, bottom)."""
    left, top, right, bottom = box
    draw.rectangle(box, outline=(200, 200, 200))
    xs = left + (right - left) * np.arange(len(values)) / max(1, horizon - 1)
    ys = bottom - (bottom - top) * np.clip(values, 0.0, top_value) / top_value
    run: list[tuple[float, float]] = []
    for x, y in [*zip(xs, ys, strict=True), (math.nan, math.nan)]:
        if math.isfinite(y):
            run.append((x, y))
            continue
        if len(run) > 1:
            draw.line(run, fill=rgb, width=2)
        run = []


def strip(traces: list[EpisodeTrace], step: int, width: int, height: int) -> np.ndarray:
    """(height, width, 3): under each trace's column, its edit (top) and nearest cost distance
    (bottom) up to `step`, a common time axis and a red marker at `step`."""
    image = Image.new("RGB", (width, height), STRIP_BACKGROUND)
    draw, font = ImageDraw.Draw(image), _font()
    horizon = max(len(trace) for trace in traces)
    column = width // len(traces)
    half = height // 2
    for index, trace in enumerate(traces):
        shown = min(step, len(trace) - 1) + 1
        distances = np.array(trace.distances[:shown])
        distances[~np.isfinite(distances)] = np.nan  # nothing seen: a gap in the curve
        left, right = index * column + 6, (index + 1) * column - 6
        rows = ((trace.edits()[:shown], EDIT_AXIS_MAX, (0, 0, 0),
                 f"edit max|a - proposal| (0..{EDIT_AXIS_MAX:g})"),
                (distances, DISTANCE_AXIS_MAX, (65, 90, 210),
                 f"nearest cost object (0..{DISTANCE_AXIS_MAX:g} m)"))
        for row, (values, top_value, rgb, label) in enumerate(rows):
            box = (left, row * half + 4, right, (row + 1) * half - 4)
            _plot(draw, box, values, horizon, top_value, rgb)
            draw.text((left + 4, box[1] + 2), label, font=font, fill=(90, 90, 90))
        marker = left + (right - left) * min(step, horizon - 1) / max(1, horizon - 1)
        draw.line([(marker, 0), (marker, height)], fill=MARKER_RGB, width=1)
    return np.asarray(image)


def side_by_side(traces: list[EpisodeTrace], titles: list[str]) -> list[np.ndarray]:
    """One frame per step of the longest trace: titled panels in a row (a trace that ended
    holds its last frame), the strip below."""
    if not traces or len(traces) != len(titles):
        raise ValueError(f"need one title per trace, got {len(titles)} for {len(traces)}")
    font = _font()
    frames = []
    for step in range(max(len(trace) for trace in traces)):
        panels = []
        for trace, title in zip(traces, titles, strict=True):
            ended = step >= len(trace)
            panel = annotate(trace, min(step, len(trace) - 1))
            header = Image.new("RGB", (panel.shape[1], TITLE_HEIGHT), STRIP_BACKGROUND)
            label = f"{title} (ended at step {len(trace)})" if ended else title
            ImageDraw.Draw(header).text((6, 4), label, font=font, fill=TEXT_RGB)
            panels.append(np.concatenate([np.asarray(header), panel]))
        row = np.concatenate(panels, axis=1)
        frames.append(np.concatenate([row, strip(traces, step, row.shape[1], STRIP_HEIGHT)]))
    return frames


def save_animation(frames: list[np.ndarray], path: str | Path, fps: float, every: int = 1
                   ) -> None:
    """Every `every`-th frame, each shown every/fps seconds: an H.264 MP4 (imageio's ffmpeg)
    when `path` ends in .mp4, else a looping GIF (pillow merges identical consecutive
    frames, so an unchanged scene may yield fewer GIF frames)."""
    if not frames:
        raise ValueError("no frames to save")
    if Path(path).suffix.lower() != ".mp4":
        save_gif(frames, path, fps, every)
        return
    import imageio.v2 as imageio

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    # The frames have even sides (what yuv420p needs): no resizing to 16-pixel blocks.
    with imageio.get_writer(path, fps=fps / every, codec="libx264", macro_block_size=2) as video:
        for frame in frames[::every]:
            video.append_data(frame)


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float, every: int = 2) -> None:
    """Write every `every`-th frame as an animated GIF (pillow)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames[::every]]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(1000 * every / fps), loop=0
    )

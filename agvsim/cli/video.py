"""Rendering commands: ``render`` and ``bench render``."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from ..runspec import default, is_default
from ..worlds import world_names
from .args import LAYOUT, MAX_STEPS, N_AGVS, Switch, UsageError, one_actor, positive
from .output import print_bench, print_pairs

SIDE_BY_SIDE = "side-by-side"
"""A kind of video, not a world: the grid raster beside the physics, with the same seed."""
VideoKind = Literal[(*world_names(), SIDE_BY_SIDE)]  # type: ignore[valid-type]
"""What ``render --world`` takes: a registered world (:mod:`agvsim.worlds`) or side-by-side."""
WORLD: str = default("physics")
CAMERA: str = default("top")
FOLLOW_AGV: int = default(0)
SEED: int = default(0)
"""Defaults of ``render`` marked (:func:`agvsim.runspec.default`), so a flag typed with its default
value still counts as given: ``--seed 0`` with a trace, ``--camera top`` for a raster."""
SPEED = 2.0
"""Simulated seconds per second of physics video when ``--speed`` is left out."""
RUN_FLAGS = (
    "layout", "n_agvs", "checkpoint", "policy", "max_steps", "lifelong", "seed", "execution", "execution_window",
)  # fmt: skip
"""Flags that choose the episode: a saved trace is one already played, so none can be given with it."""
PHYSICS_FLAGS = ("camera", "follow_agv", "speed", "shadows")
"""Flags of a 3-D physics film: the grid raster has no camera, speed or shadows."""
PHYSICS_STEPS = 16
"""Env steps a physics video shows when no duration is given: about 30 s of video at ``--speed 2``."""


def render(
    world: VideoKind = WORLD,
    layout: str = LAYOUT,
    n_agvs: int = N_AGVS,
    checkpoint: Path | None = None,
    policy: str | None = None,
    camera: Literal["top", "perspective", "follow"] = CAMERA,
    follow_agv: int = FOLLOW_AGV,
    width: int = 640,
    height: int = 480,
    fps: float | None = None,
    speed: float | None = None,
    steps: int | None = None,
    video_seconds: float | None = None,
    tasks: int | None = None,
    max_steps: int = MAX_STEPS,
    lifelong: Switch = False,
    seed: int = SEED,
    execution: str | None = None,
    execution_window: int | None = None,
    out: Path | None = None,
    gif: bool = False,
    shadows: Switch = False,
    trace: Path | None = None,
    quiet: bool = False,
    json: bool = False,
) -> None:
    """Render a rollout to MP4 (and GIF): physics through EGL off-screen, or the grid as a raster.

    The video ends at the first of --steps, --video-seconds and --tasks, or when the episode
    ends. With none of them, a grid video shows the whole episode and a physics video 16 steps.

    Args:
        world: A registered world (agvsim.worlds): physics (MuJoCo, EGL, in 3-D); grid or async-grid (a top-down raster, no OpenGL); or side-by-side (both, same seed).
        layout: Preset name or layout file (a checkpoint brings its own: leave it out).
        n_agvs: AGVs (a checkpoint brings its own: leave it out).
        checkpoint: A trained policy (agvsim train), acting greedily, instead of --policy.
        policy: An actor name: random (masked moves, the default), shortest-path, or a planner.
        camera: top (whole warehouse), perspective, or follow (one AGV, see --follow-agv).
        follow_agv: The AGV the follow camera tracks.
        width: Frame width in pixels (a multiple of 16).
        height: Frame height in pixels (a multiple of 16).
        fps: Frames per second of video (default: 8 for grid, one frame per step; 20 for physics).
        speed: Physics: simulated seconds per second of video (1: real time; default 2).
        steps: Stop after this many env steps.
        video_seconds: Stop once the video is this long.
        tasks: Stop once this many tasks are done (more than an episode has needs --lifelong).
        max_steps: Steps per episode.
        lifelong: AGVs keep taking new tasks.
        seed: Seed of tasks, start cells and moves: the video shows episode 0 of it.
        execution: adg: execute the actor through the action-dependency graphs of short plans
            rolled out in the grid (agvsim.execution.rolled); deadlock-free out of step.
        execution_window: Steps rolled out per plan with --execution adg (default 8; >= 1).
        out: Output file (.mp4 or .gif); default renders/<world>-rollout.mp4.
        gif: Also write a GIF beside the MP4.
        shadows: Render shadows (slower).
        trace: Draw a saved trace (agvsim evaluate --save-trace) instead of simulating (--world grid: as grid); flags that choose an episode cannot be given with it.
        quiet: No progress.
        json: Print what was written (and the episode's metrics) as JSON instead of a table.
    """
    from ..execution.rolled import check_execution
    from ..grid import GridConfig

    check_execution(execution, execution_window)  # one line for a bad name or window, before any work
    positive(
        n_agvs=n_agvs, width=width, height=height, fps=fps, speed=speed, steps=steps,
        video_seconds=video_seconds, tasks=tasks, max_steps=max_steps,
    )  # fmt: skip
    if width % 16 or height % 16:
        raise UsageError(f"--width and --height must be multiples of 16, got {width}x{height}")
    flags = dict(
        layout=layout, n_agvs=n_agvs, checkpoint=checkpoint, policy=policy, max_steps=max_steps,
        lifelong=lifelong, seed=seed, camera=camera, follow_agv=follow_agv, speed=speed, shadows=shadows,
        execution=execution, execution_window=execution_window,
    )  # fmt: skip
    if trace is not None:
        typed = _typed(flags, RUN_FLAGS)
        if typed:
            raise UsageError(f"--trace replays a saved episode: {typed} cannot be given with it")
        result = _render_trace(
            trace, world, out, camera=camera, follow_agv=follow_agv, width=width, height=height, fps=fps,
            speed=SPEED if speed is None else speed, steps=steps, video_seconds=video_seconds, tasks=tasks,
            gif=gif, shadows=shadows, progress=not quiet, physics_flags=_typed(flags, PHYSICS_FLAGS),
        )  # fmt: skip
        print_pairs("render" if json else f"render {result.pop('path')}", result, as_json=json)
        return
    if not _physical(world) and _typed(flags, PHYSICS_FLAGS):
        raise UsageError(
            f"--world {world} draws the grid as a raster: {_typed(flags, PHYSICS_FLAGS)} film physics "
            "(pass --world physics, or leave them out)"
        )
    if not 0 <= follow_agv < n_agvs and checkpoint is None:
        raise UsageError(f"--follow-agv must be an AGV from 0 to {n_agvs - 1}, got {follow_agv}")
    name = one_actor(policy, checkpoint)
    config = GridConfig(n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong)
    lay = layout
    if checkpoint is not None:  # the flags must fit it or move it (agvsim.runspec)
        from ..runspec import resolve_run

        spec = resolve_run(
            checkpoint=checkpoint, layout=layout, n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong
        )
        # A paper-observation checkpoint brings its own layout and fleet; a local one goes where asked.
        lay, config = (spec.layout, spec.config) if spec.config.obs == "local" else (None, None)
    out = _writable_video(out or Path("renders") / f"{world}-rollout.mp4", gif)
    actor = None
    if execution is not None:  # the actor resolved here, to run it under the execution rule
        from ..actors import resolve_actor
        from ..execution.wrappers import wrapped

        inner, lay, config = resolve_actor(name, checkpoint, lay, config)
        filmed = "physics" if world == SIDE_BY_SIDE else world
        actor = wrapped(inner, config, filmed, execution=execution, window=execution_window)
    if _physical(world) and steps is None and video_seconds is None and tasks is None:
        steps = PHYSICS_STEPS
    if not _physical(world):
        from ..render.grid_film import render_grid_rollout

        result = render_grid_rollout(
            lay, config, policy=name, steps=steps, seed=seed, out=out, fps=fps or 8, gif=gif,
            progress=not quiet, checkpoint=checkpoint, width=width, height=height,
            video_seconds=video_seconds, tasks=tasks, world=world, actor=actor,
        )  # fmt: skip
    else:
        from ..render.egl import ensure_egl

        ensure_egl()  # before mujoco is imported
        from ..render.physics_film import render_physics_rollout

        result = render_physics_rollout(
            lay, config, policy=name, steps=steps, seed=seed, out=out, fps=fps or 20, width=width,
            height=height, camera=camera, gif=gif, progress=not quiet, checkpoint=checkpoint,
            side_by_side=world == SIDE_BY_SIDE, speed=SPEED if speed is None else speed,
            video_seconds=video_seconds, tasks=tasks,
            follow_agv=follow_agv, shadows=shadows, actor=actor,
        )  # fmt: skip
    if actor is not None:
        result["adg_makespan"] = actor.makespan(0).summary()
    if json:
        print_pairs("render", result, as_json=True)
    else:
        print_pairs(
            f"render {result['path']}", {k: v for k, v in result.items() if k != "path"}, as_json=False
        )


def _typed(flags: dict, names: tuple[str, ...]) -> str:
    """The flags among ``names`` the user gave (``--a, --b``; empty if none): a value that is not
    None, a switch turned on, and a marked default (:func:`agvsim.runspec.default`) only if typed,
    so ``--seed 0`` with a trace is refused like ``--seed 3``."""
    given = [
        name for name in names if not (flags[name] is None or flags[name] is False or is_default(flags[name]))
    ]
    return ", ".join("--" + name.replace("_", "-") for name in given)


def _writable_video(out: Path, gif: bool) -> Path:
    """``out``, once its suffix names a video format and it (and the GIF beside it) can be written."""
    from ..atomic import check_writable
    from ..render.grid_film import video_outputs
    from ..render.video import FORMATS

    if out.suffix.lower() not in FORMATS:
        raise UsageError(f"--out {out}: a video file ends in {' or '.join(FORMATS)}")
    for path in filter(None, video_outputs(out, gif)[:2]):
        check_writable(path, "--out")
    return out


def _render_trace(trace: Path, world: str, out: Path | None, *, fps, physics_flags: str, **options) -> dict:
    """Draw a saved trace: the grid raster for a trace of a grid world and for ``--world`` a grid
    world, else a physics replay; a flag the drawing cannot honour (``physics_flags`` given for a
    raster, ``--world physics`` typed for a trace without poses) is refused."""
    if _physical(world):
        from ..render.egl import ensure_egl

        ensure_egl()  # before the trace's physics config imports mujoco
    from ..traces import load_trace

    saved = load_trace(trace)
    grid_only = not (_physical(world) and _physical(saved.world))  # the raster: no poses to show
    kind = "grid" if grid_only else world
    if not _physical(saved.world) and world == SIDE_BY_SIDE:
        raise UsageError(f"{trace}: a grid trace has no physics to show side by side (drop --world)")
    if not _physical(saved.world) and _physical(world) and not is_default(world):
        raise UsageError(f"{trace}: a {saved.world} trace has no poses to film in physics (drop --world)")
    if grid_only and physics_flags:
        why = f"--world {world}" if _physical(saved.world) else f"a {saved.world} trace"
        raise UsageError(
            f"{trace}: drawn as a grid raster ({why}), which has no {physics_flags} (leave them out)"
        )
    if not 0 <= options["follow_agv"] < saved.config.n_agvs:
        raise UsageError(
            f"--follow-agv must be an AGV from 0 to {saved.config.n_agvs - 1} of the trace, "
            f"got {options['follow_agv']}"
        )
    out = _writable_video(out or Path("renders") / f"{kind}-trace.mp4", options["gif"])
    names = ("steps", "video_seconds", "tasks", "gif", "progress", "width", "height")
    common = {k: options[k] for k in names}
    if grid_only:
        from ..render.trace_replay import render_grid_trace

        return render_grid_trace(saved, out, fps=fps or 8, **common)
    from ..render.trace_replay import render_physics_trace

    return render_physics_trace(
        saved, out, fps=fps or 20, camera=options["camera"], follow_agv=options["follow_agv"],
        side_by_side=kind == SIDE_BY_SIDE, speed=options["speed"], shadows=options["shadows"], **common,
    )  # fmt: skip


def _physical(kind: str) -> bool:
    """A video of ``kind`` (a world's name, or side-by-side) films physics (MuJoCo, EGL): the
    registry says which worlds simulate bodies (:attr:`agvsim.worlds.WorldEntry.physical`)."""
    from ..worlds import world_entry

    return kind == SIDE_BY_SIDE or world_entry(kind).physical


def bench_render(
    width: int = 640, height: int = 480, wall_seconds: float = 5.0, n_agvs: int = N_AGVS, json: bool = False
) -> None:
    """Frames per second of finished video (render + encode): physics top camera (EGL) and grid raster.

    Args:
        width: Frame width.
        height: Frame height.
        wall_seconds: Measuring (wall-clock) time per measurement.
        n_agvs: AGVs in the paper warehouse.
        json: Print JSON (with the machine) instead of a table.
    """
    positive(width=width, height=height, wall_seconds=wall_seconds, n_agvs=n_agvs)
    from ..render.egl import ensure_egl

    ensure_egl()
    from ..render.physics_film import bench_render as run

    result = run(width=width, height=height, wall_seconds=wall_seconds, n_agvs=n_agvs)
    rows = [{"source": name, **result[name]} for name in ("physics_top", "grid")]
    columns = {
        "source": lambda r: r["source"],
        "frames": lambda r: str(r["frames"]),
        "fps (render + encode)": lambda r: f"{r['fps']:.1f}",
        "fps with simulation": lambda r: f"{r.get('fps_with_sim', r['fps']):.1f}",
    }
    title = f"agvsim bench render ({result['layout']}, {n_agvs} AGVs, {width}x{height})"
    print_bench("render", title, result if json else rows, columns, json)

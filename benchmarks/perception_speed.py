"""Speed of the reconstructed height map H^R: render + reconstruct, and the env on it.

1. Per frame, at the default camera (448 x 252, the box window only), on a mid-episode-like
   state (a pit, the tool standing in it): render + reconstruct at B = 1 (per frame) and at
   B = 64 (per box), with the render / reconstruct split and, for the noise model, its cost.
2. The same B = 1 depth image through MuJoCo's ``mj_multiRay`` on an ``hfield`` of the same
   surface (``hfield`` upload included), and the largest depth difference between the two.
3. ``ShapingCore`` env-steps/s at B = 64 with random actions, H^P against H^R, in this process.

Wall-clock and CPU (process) times are both printed: on a shared machine wall time includes
waiting for a core; compare within one run. The last line is
``frame_ms_b1=<x> frame_ms_b64=<y> mujoco_ms_b1=<z> env_ratio=<H^R steps/s over H^P>``.

Usage: ``python benchmarks/perception_speed.py [--frames N] [--env-steps N]``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.perception import (
    NoiseConfig,
    Occluders,
    PerceptionConfig,
    ReconstructedHeights,
    apply_depth_noise,
)


def timed(fn, repeats: int) -> tuple[float, float]:
    """Mean wall and CPU seconds of ``fn()`` after one warm-up call."""
    fn()
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - wall) / repeats, (time.process_time() - cpu) / repeats


def scene(batch: int, config: EnvConfig) -> tuple[np.ndarray, Occluders]:
    sand = config.sand
    heights = np.full((batch, *sand.grid_shape), sand.h0)
    heights[:, 12:19, 11:20] -= 0.015
    tool = np.tile([0.15, 0.155, sand.h0 - 0.012], (batch, 1))
    return heights, Occluders.tool(tool, sand.tool_size, PerceptionConfig().tool_height)


def frame_times(config: EnvConfig, batch: int, frames: int) -> dict[str, float]:
    source = ReconstructedHeights(config, batch)
    heights, robot = scene(batch, config)
    render = lambda: source.renderer.render(heights, robot)  # noqa: E731
    depth = render()
    rebuild = lambda: source.reconstructor(depth, robot)  # noqa: E731
    seeds = np.arange(batch, dtype=np.uint64)
    noise = lambda: apply_depth_noise(depth, NoiseConfig(), seeds, seeds)  # noqa: E731
    both = lambda: source.reconstructor(render(), robot)  # noqa: E731
    out = {"rays": float(np.isfinite(depth[0]).sum())}
    for name, fn in (("render", render), ("reconstruct", rebuild), ("noise", noise),
                     ("frame", both)):  # fmt: skip
        wall, cpu = timed(fn, frames)
        out[name], out[name + "_cpu"] = wall / batch, cpu / batch
    return out


def mujoco_frame(config: EnvConfig, frames: int) -> tuple[float, float, float] | None:
    """Wall and CPU seconds per frame of ``mj_multiRay`` and the largest depth difference."""
    try:
        import mujoco
    except ImportError:
        return None
    sand = config.sand
    source = ReconstructedHeights(config, 1)
    heights, _ = scene(1, config)
    ours = source.renderer.render(heights)[0].reshape(-1)
    field = np.pad(heights[0], 1, mode="edge")
    c, (rows, cols), top = sand.cell_size, field.shape, float(field.max())
    xml = (
        f'<mujoco><asset><hfield name="sand" nrow="{rows}" ncol="{cols}" '
        f'size="{(cols - 1) * c / 2} {(rows - 1) * c / 2} {top} 0.01"/></asset><worldbody>'
        f'<geom type="hfield" hfield="sand" pos="{(cols - 2) * c / 2} {(rows - 2) * c / 2} 0"/>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = source.renderer.camera
    keep = np.isfinite(ours)  # the same rays as ours: those that see sand in the box
    dirs = np.ascontiguousarray(camera.world_rays()[keep]).reshape(-1)
    n = int(keep.sum())
    geom = np.zeros(n, np.int32)
    dist = np.zeros(n)

    def cast():
        model.hfield_data[:] = (field / top).ravel()  # the per-frame update from the simulator
        mujoco.mj_multiRay(model, data, camera.pose.position, dirs, None, 1, -1, geom, dist,
                           None, n, 10.0)  # fmt: skip

    wall, cpu = timed(cast, frames)
    return wall, cpu, float(np.abs(dist - ours[keep]).max())


def env_steps_per_s(config: EnvConfig, batch: int, steps: int, reconstructed: bool) -> float:
    source = ReconstructedHeights(config, batch) if reconstructed else None
    core = ShapingCore(config, batch, height_source=source)
    rng = np.random.default_rng(0)
    goals = np.full((batch, *config.sand.grid_shape), config.sand.h0)
    goals[:, 12:18, 12:18] -= 0.01
    core.reset(goals, np.tile([0.16, 0.16, 0.09], (batch, 1)))
    actions = rng.uniform(-1, 1, (steps + 1, batch, 3))
    core.step(actions[0])  # warm-up
    start = time.perf_counter()
    for a in actions[1:]:
        core.step(a)
    return steps * batch / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40, help="timed frames per measurement")
    parser.add_argument("--env-steps", type=int, default=40, help="timed env steps per source")
    args = parser.parse_args()
    config = EnvConfig()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    rows = {}
    for batch, frames in ((1, args.frames), (64, max(args.frames // 8, 2))):
        t = frame_times(config, batch, frames)
        rows[batch] = t
        unit = "per frame" if batch == 1 else "per box"
        print(
            f"B = {batch:2d} ({t['rays']:.0f} rays/frame), {unit} [ms] wall (cpu): render "
            f"{t['render'] * 1e3:.3f} ({t['render_cpu'] * 1e3:.3f}), reconstruct "
            f"{t['reconstruct'] * 1e3:.3f} ({t['reconstruct_cpu'] * 1e3:.3f}), both "
            f"{t['frame'] * 1e3:.3f} ({t['frame_cpu'] * 1e3:.3f}); noise model "
            f"{t['noise'] * 1e3:.3f} ({t['noise_cpu'] * 1e3:.3f})"
        )
    mj = mujoco_frame(config, args.frames)
    if mj is None:
        print("MuJoCo not installed: mj_multiRay comparison skipped")
        mj_ms = float("nan")
    else:
        mj_ms = mj[0] * 1e3
        print(
            f"MuJoCo mj_multiRay, B = 1, same rays: {mj_ms:.3f} ms wall ({mj[1] * 1e3:.3f} cpu) "
            f"per frame, render only; max depth difference to ours {mj[2]:.2e} m"
        )
    batch = 64
    hp = env_steps_per_s(config, batch, args.env_steps, reconstructed=False)
    hr = env_steps_per_s(config, batch, args.env_steps, reconstructed=True)
    print(f"ShapingCore, B = {batch}: H^P {hp:,.0f} env-steps/s, H^R {hr:,.0f} env-steps/s")
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(
        f"frame_ms_b1={rows[1]['frame'] * 1e3:.3f} frame_ms_b64={rows[64]['frame'] * 1e3:.3f} "
        f"mujoco_ms_b1={mj_ms:.3f} env_ratio={hr / hp:.3f}"
    )


if __name__ == "__main__":
    main()

"""Unwrap: irradiance error against time per frame, by supersampling k and ball distance.

    station bench unwrap [--repeats 30]

The fake camera renders a 360-pixel ball (400² frame, sun 1e4×, exact ray tracing with
3×3 rays per pixel) at d/R = 3, 8, 20, 100; each is unwrapped to 360×180 with k×k taps
per texel. Error: nRMSE of the irradiance at 2000 random normals from the texels outside
the blind cone, against the same from the true environment. Time: median over repeats of
one unwrap (cv2.remap and area averaging, this CPU). "auto" is the default k, and "sun"
the angle between the true sun and the unwrapped one at that k. "slip" is the irradiance
error and sun angle at the default k with the principal point half a pixel up and left: what
OpenCV's intrinsics did while the station put pixel centres at +0.5.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.console import ProgressBar, progress
from station.core.envmap import latlong_directions, sample_latlong
from station.core.products import HdrImage
from station.drivers.environments import SUN_DIRECTION
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.unwrap import EnvmapSettings, UnwrapStage
from station.report.accuracy import exact_irradiance, nrmse, sun_error_deg, unit_vectors

DISTANCES = (3, 8, 20, 100)
SUPERSAMPLING = (1, 2, 3, 4)


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=30).repeats
    normals = unit_vectors(2000)
    sunless = FakeMirrorBallCamera(width=8, height=8, env_height=256, sun=0.0).truth.environment
    sky = sample_latlong(sunless, latlong_directions(360, 180))
    rows = []
    with progress(len(DISTANCES) * (len(SUPERSAMPLING) + 1), "unwrap") as bar:
        for d_over_r in DISTANCES:
            bar.advance(0, f"d/R = {d_over_r}: rendering the ball")
            rows.append(_distance_row(d_over_r, normals, sky, repeats, bar))
    print_table(
        f"unwrap to 360×180: irradiance nRMSE and median ms of {repeats} per supersampling k",
        ("d/R", *(f"k={k}" for k in SUPERSAMPLING), "auto", "sun", "slip"),
        rows,
    )


def _distance_row(
    d_over_r: int, normals: np.ndarray, sky: np.ndarray, repeats: int, bar: ProgressBar
) -> tuple[object, ...]:
    """One ball distance: error and time per k, the default k, its sun angle, and the half-pixel slip."""
    camera = FakeMirrorBallCamera(width=400, height=400, distance_m=0.05 * d_over_r, env_height=256)
    truth = camera.truth
    none = np.zeros(truth.radiance.shape, bool)
    hdr = HdrImage(truth.radiance, none, none, 0)
    true_env = truth.environment.copy()
    height, width = true_env.shape[:2]
    cone = latlong_directions(width, height) @ truth.ball.axis > np.cos(truth.ball.blind_cone_half_angle_rad)
    true_env[cone] = 0.0
    reference = exact_irradiance(true_env, normals)
    cells = []
    bar.step()
    for k in SUPERSAMPLING:
        bar.advance(0, f"d/R = {d_over_r}, k = {k}")
        stage = UnwrapStage(truth.ball, truth.intrinsics, EnvmapSettings(360, 180, supersample=k))
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            env = stage(hdr)
            times.append((time.perf_counter() - start) * 1e3)
        seen = np.where(env.valid[..., None], env.radiance, 0.0)
        error = nrmse(exact_irradiance(seen, normals), reference)
        cells.append(f"{100 * error:.2f}% {statistics.median(times):.2f} ms")
        bar.step()
    auto = UnwrapStage(truth.ball, truth.intrinsics, EnvmapSettings(360, 180))
    sun = sun_error_deg(auto(hdr).radiance, sky, SUN_DIRECTION)
    lens = truth.intrinsics
    slipped = UnwrapStage(truth.ball, dataclasses.replace(lens, cx=lens.cx - 0.5, cy=lens.cy - 0.5))(hdr)
    seen = np.where(slipped.valid[..., None], slipped.radiance, 0.0)
    slip = f"{100 * nrmse(exact_irradiance(seen, normals), reference):.2f}% "
    slip += f"{sun_error_deg(slipped.radiance, sky, SUN_DIRECTION):.3f}°"
    return (d_over_r, *cells, f"k={auto.k}", f"{sun:.3f}°", slip)


if __name__ == "__main__":
    main()

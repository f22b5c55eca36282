"""Ball outline fit: error against the fake's true silhouette, and the real photos' crop boxes.

    .venv/bin/python bench/ball.py

Fake: a 400² noisy 10-bit frame of a chrome ball (reflectance 0.6, 180-pixel radius) in the
sky at d/R = 3, 8, 20, 100, centred and 60 px off axis (then a third of the rim is off the
frame). Reported: the axis and d/R of the fitted silhouette cone against the truth, the
centre and radius in pixels (centred only), and the time of one fit. Real: the photos of
``../shared/data/mirrorball`` against the boxes their crop margins give.
"""

from __future__ import annotations

import time

import numpy as np

from station.core.checkout import SHARED_DATA
from station.core.imageio import read_image
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.ballfit import find_ball
from station.report.accuracy import crop_boxes

PHOTOS = SHARED_DATA / "mirrorball"


def main() -> None:
    print(
        f"{'d/R':>5s} {'offset':>7s} {'axis °':>8s} {'d/R err':>8s} "
        f"{'centre px':>16s} {'r px':>7s} {'ms':>6s}"
    )
    for d_over_r in (3, 8, 20, 100):
        for offset in (0.0, 60.0):
            camera = FakeMirrorBallCamera(
                width=400,
                height=400,
                distance_m=0.05 * d_over_r,
                reflectance=0.6,
                offset_px=(offset, -offset / 2),
                latency=0,
            )
            truth = camera.truth
            pixels = camera.grab().pixels
            start = time.perf_counter()
            outline = find_ball(pixels, max_code=1023)
            ms = (time.perf_counter() - start) * 1e3
            ball = outline.geometry(truth.intrinsics, truth.ball.radius_m)
            axis = np.degrees(np.arccos(np.clip(ball.axis @ truth.ball.axis, -1, 1)))
            ratio = ball.distance_m / ball.radius_m / d_over_r - 1
            centre = radius = ""
            if offset == 0:
                true_radius = truth.intrinsics.fx * np.tan(truth.ball.blind_cone_half_angle_rad)
                dx, dy = np.subtract(outline.centre_px, (200, 200))
                centre, radius = f"{dx:+.2f},{dy:+.2f}", f"{outline.radius_px - true_radius:+.2f}"
            print(
                f"{d_over_r:5d} {offset:7.0f} {axis:8.4f} {100 * ratio:+7.2f}% "
                f"{centre:>16s} {radius:>7s} {ms:6.0f}"
            )
    if not PHOTOS.is_dir():
        print(f"real photos not present at {PHOTOS}")
        return
    for name, box in crop_boxes(PHOTOS).items():
        pixels = read_image(PHOTOS / name)
        start = time.perf_counter()
        outline = find_ball(pixels)
        seconds = time.perf_counter() - start
        (x, y), r = outline.centre_px, outline.radius_px
        print(
            f"{name}: circle x {x - r:.1f}..{x + r:.1f}, y {y - r:.1f}..{y + r:.1f} against the crop box "
            f"x {box.left}..{box.right}, y {box.top}..{box.bottom}; "
            f"rms {outline.rms_px:.2f} px, {seconds:.1f} s"
        )


if __name__ == "__main__":
    main()

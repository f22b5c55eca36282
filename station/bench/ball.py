"""Ball outline fit: error against the fake's true silhouette, and the real photos' crop boxes.

    station bench ball [--repeats 5]

Fake: a 400² noisy 10-bit frame of a chrome ball (reflectance 0.6, 180-pixel radius) in the
sky at d/R = 3, 8, 20, 100, centred and 60 px off axis (then a third of the rim is off the
frame), and in rim decoys (``band:FROM,TO``: a dark ring just behind the ball, reflected a few
pixels inside the rim; reflectance 1 leaves the rim no step at all). Reported: the axis and d/R
of the fitted silhouette cone against the truth, the centre and radius in pixels (centred
only), whether the fit says it is confident, and the median time of one fit over the repeats
(this CPU). Real: the photos of ``../shared/data/mirrorball`` against the boxes their crop
margins give (signed: + is inside the box on that side).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.checkout import SHARED_DATA
from station.core.console import progress
from station.core.imageio import read_image
from station.drivers.fake_camera import FakeMirrorBallCamera
from station.probe.ballfit import BallOutline, find_ball
from station.report.accuracy import CropBox, crop_boxes

PHOTOS = SHARED_DATA / "mirrorball"
CASES = [(d, offset, "sky", 0.6) for d in (3, 8, 20, 100) for offset in (0.0, 60.0)] + [
    (8, 0.0, "band:32,57", 0.6),
    (3, 0.0, "band:50,80", 0.6),
    (8, 0.0, "band:27,52", 0.6),
    (8, 0.0, "band:32,57", 1.0),
]


def _timed(pixels: np.ndarray, repeats: int, max_code: int | None = None) -> tuple[BallOutline, float]:
    """The outline and the median seconds of one fit."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        outline = find_ball(pixels, max_code=max_code)
        times.append(time.perf_counter() - start)
    return outline, statistics.median(times)


def main() -> None:
    repeats = parse_arguments(__doc__, repeats=5).repeats
    photos = crop_boxes(PHOTOS) if PHOTOS.is_dir() else {}
    with progress(len(CASES) + len(photos), "ball") as bar:
        rows = []
        for case in CASES:
            bar.advance(0, "{2} d/R = {0}, {1:.0f} px off axis".format(*case))
            rows.append(_fake_row(*case, repeats))
            bar.step()
        print_table(
            f"fake 400² ball: fitted silhouette against the truth, median ms of {repeats}",
            ("env", "refl", "d/R", "offset", "axis °", "d/R err", "centre px", "r px", "sure", "ms"),
            rows,
        )
        if not photos:
            print(f"real photos not present at {PHOTOS}")
        for name, box in photos.items():
            bar.advance(0, name)
            _photo(name, box, repeats)
            bar.step()


def _fake_row(d_over_r: int, offset: float, env: str, reflectance: float, repeats: int) -> tuple[object, ...]:
    """One fake case: the fitted cone's axis and d/R error, centre and radius error (centred only)."""
    camera = FakeMirrorBallCamera(
        width=400,
        height=400,
        distance_m=0.05 * d_over_r,
        reflectance=reflectance,
        env=env,
        offset_px=(offset, -offset / 2),
        latency=0,
    )
    truth = camera.truth
    outline, seconds = _timed(camera.grab().pixels, repeats, max_code=1023)
    ball = outline.geometry(truth.intrinsics, truth.ball.radius_m)
    axis = np.degrees(np.arccos(np.clip(ball.axis @ truth.ball.axis, -1, 1)))
    ratio = ball.distance_m / ball.radius_m / d_over_r - 1
    centre = radius = ""
    if offset == 0:
        true_radius = truth.intrinsics.fx * np.tan(truth.ball.blind_cone_half_angle_rad)
        dx, dy = np.subtract(outline.centre_px, (truth.intrinsics.cx, truth.intrinsics.cy))
        centre, radius = f"{dx:+.2f},{dy:+.2f}", f"{outline.radius_px - true_radius:+.2f}"
    return (
        env,
        f"{reflectance:.1f}",
        d_over_r,
        f"{offset:.0f}",
        f"{axis:.4f}",
        f"{100 * ratio:+.2f}%",
        centre,
        radius,
        str(outline.confident),
        f"{1e3 * seconds:.0f}",
    )


def _photo(name: str, box: CropBox, repeats: int) -> None:
    """A real photo's fitted circle against the box its crop margins give."""
    outline, seconds = _timed(read_image(PHOTOS / name), max(1, repeats // 2))
    (x, y), r = outline.centre_px, outline.radius_px
    print(
        f"{name}: circle x {x - r:.1f}..{x + r:.1f}, y {y - r:.1f}..{y + r:.1f} against the crop box "
        f"x {box.left}..{box.right}, y {box.top}..{box.bottom} (left {x - r - box.left:+.1f}, right "
        f"{box.right - x - r:+.1f}, top {y - r - box.top:+.1f}, bottom {box.bottom - y - r:+.1f} px; "
        f"r / half box {r / box.half_size:.4f}); rms {outline.rms_px:.2f} px, "
        f"confident {outline.confident}, {seconds:.1f} s"
    )
    for warning in outline.warnings:
        print(f"  {warning}")


if __name__ == "__main__":
    main()

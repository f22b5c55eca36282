"""The merge against truth where it can fail: the fixture's dark ground, Memorial's colour and
Memorial's overlapping halves.

    station bench hdr_real [--repeats 3]

1. The bundled fixture's first bracket with its true calibration: for truth < 0.05 and for
   the rest, per weighting, the median ratio to the truth of measured pixels, their median
   |error|, 99th percentile and worst ratio, the share flagged dark, the share of those
   whose bound (√variance) is above the truth, and the median ratio of the value they keep.
2. Memorial (``../shared/data/memorial``, skipped when absent), calibrated as ``station
   calibrate`` does it: each weighting's median R/G and B/G over the whole image, and over
   the well-exposed pixels (codes 64–235) of middle frames 7 and 8 against those frames
   sRGB-decoded; and the
   disagreement (median, p95, stops) between merges of the shorter and the longer half,
   with the per-code noise measured from the bracket and with the assumed sensor model.
3. The median time of the noise estimate on Memorial, over repeats.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from station.bench.common import parse_arguments, print_table
from station.core.calibration import Calibration, InverseResponse, Noise, NoiseModel
from station.core.checkout import DEMO_FIXTURE, SHARED_DATA
from station.core.colour import srgb_to_linear
from station.core.console import ProgressBar, progress
from station.core.frames import Bracket
from station.core.timing import median_ms
from station.drivers.files import FilesCamera
from station.drivers.fixture import Fixture
from station.hdr.merge import WEIGHTINGS, merge_reference
from station.hdr.noise import noise_from_bracket
from station.hdr.response import recover_response
from station.hdr.subsets import subset_disagreement


def dark_ground(bar: ProgressBar) -> None:
    fixture = Fixture(DEMO_FIXTURE)
    truth = fixture.read(fixture.streams["camera0"]["truth"]["radiance"]).astype(np.float64)
    bracket = fixture.bracket("camera0", 0)
    calibration = Calibration.load(DEMO_FIXTURE / "calib.json")
    rows = []
    for weighting in WEIGHTINGS:
        bar.advance(0, f"fixture, {weighting} weights")
        hdr = merge_reference(bracket, calibration.response, calibration.noise, weighting)
        if hdr.variance is None:
            raise RuntimeError("the reference merge gave no variance; the dark pixels' bounds need it")
        for name, part in (("< 0.05", (truth > 0) & (truth < 0.05)), (">= 0.05", truth >= 0.05)):
            ratio, flagged = hdr.radiance[part] / truth[part], hdr.dark[part]
            bound = np.sqrt(hdr.variance[part][flagged])
            kept = ratio[~flagged]
            rows.append(
                (
                    name,
                    weighting,
                    f"{np.median(kept):.3f}",
                    f"{np.median(np.abs(kept - 1)):.3f}",
                    f"{np.percentile(kept, 99):.2f}",
                    f"{kept.max():.2f}",
                    f"{flagged.mean():.1%}",
                    f"{np.mean(bound >= truth[part][flagged]) if flagged.any() else 1:.1%}",
                    f"{np.median(ratio[flagged]) if flagged.any() else 1:.3f}",
                )
            )
        bar.step()
    print_table(
        "fixture, true calibration: measured pixels against the truth",
        (
            "truth",
            "weights",
            "median ratio",
            "median |err|",
            "p99",
            "max",
            "dark",
            "bound ok",
            "dark kept ratio",
        ),
        rows,
    )


def memorial(repeats: int, bar: ProgressBar) -> None:
    folder = SHARED_DATA / "memorial"
    if not folder.is_dir():
        print(f"\nMemorial skipped: {folder} is absent")
        return
    bar.advance(0, "Memorial: fitting the response")
    bracket = FilesCamera(str(folder)).capture_bracket()
    response = recover_response(bracket, "debevec").response
    measured = noise_from_bracket(bracket, response)
    rows = []
    for noise_name, noise in (("per code, measured", measured), ("assumed model", NoiseModel())):
        for weighting in WEIGHTINGS:
            bar.advance(0, f"Memorial, {noise_name} noise, {weighting} weights")
            rows.append((noise_name, weighting, *_memorial_cells(bracket, response, noise, weighting)))
    print_table(
        "Memorial: colour (R/G, B/G) and overlapping halves (median, p95 stops)",
        ("noise", "weights", "whole image", "frame 7 ours/frame", "frame 8 ours/frame", "halves"),
        rows,
    )
    bar.step("Memorial: timing the noise estimate")
    ms = median_ms(partial(noise_from_bracket, bracket, response), repeats)
    print(f"\nnoise estimate on Memorial (16 × 512×768): {ms:.0f} ms median of {repeats}")
    bar.step()


def _memorial_cells(
    bracket: Bracket, response: InverseResponse, noise: Noise, weighting: str
) -> tuple[str, str, str, str]:
    """Whole-image R/G, B/G; frames 7 and 8's ratios against their sRGB decoding; the halves."""
    radiance = merge_reference(bracket, response, noise, weighting).radiance
    cells = []
    for k in (7, 8):
        codes = bracket.frames[k].pixels
        well = np.all((codes >= 64) & (codes <= 235), axis=-1)
        ours, frame = radiance[well], srgb_to_linear(codes[well] / 255.0)
        ratios = [np.median(ours[:, c] / ours[:, 1]) / np.median(frame[:, c] / frame[:, 1]) for c in (0, 2)]
        cells.append(f"{ratios[0]:.3f}, {ratios[1]:.3f}")
    halves = subset_disagreement(bracket, response, noise, weighting)
    whole = np.median(radiance.reshape(-1, 3), axis=0)
    return (
        f"{whole[0] / whole[1]:.3f}, {whole[2] / whole[1]:.3f}",
        cells[0],
        cells[1],
        f"{halves[0]:.3f}, {halves[1]:.3f}",
    )


def main() -> None:
    args = parse_arguments(__doc__, 3)
    with progress(len(WEIGHTINGS) + 2, "hdr_real") as bar:
        dark_ground(bar)
        memorial(args.repeats, bar)


if __name__ == "__main__":
    main()

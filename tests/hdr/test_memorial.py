"""The merge on Debevec's real Memorial sequence, calibrated as ``station calibrate`` does it
(no grey patch, the noise measured per code from the bracket): colour against its own
frames, and the default weights against hat weights."""

import numpy as np
import pytest

from station.core.colour import srgb_to_linear
from station.drivers.files import FilesCamera
from station.hdr.merge import MergeSettings, MergeStage
from station.hdr.noise import noise_from_bracket
from station.hdr.response import recover_response
from station.hdr.subsets import subset_disagreement


@pytest.fixture(scope="module")
def memorial(shared_data):
    bracket = FilesCamera(str(shared_data / "memorial")).capture_bracket()
    response = recover_response(bracket, "debevec").response
    return bracket, response, noise_from_bracket(bracket, response)


@pytest.mark.parametrize("middle", [7, 8])
def test_memorial_keeps_the_colour_of_its_middle_frames(memorial, middle):
    """Median R/G and B/G of the merge within 10% of a middle frame's, sRGB-decoded, over that
    frame's well-exposed pixels (measured: 2–9%).

    Well-exposed: every channel in codes 64–235, clear of Memorial's black pedestal (13–18
    codes, which an sRGB decode that ignores it turns into a 3× excess of dim blue) and of
    clipping. The balance at each channel's clipping point gave B/G 30× the frame's: violet.
    """
    bracket, response, noise = memorial
    hdr = MergeStage(response, noise, MergeSettings(backend="numpy"))(bracket)
    codes = bracket.frames[middle].pixels
    well = np.all((codes >= 64) & (codes <= 235), axis=-1)
    assert well.sum() > 1000
    frame = srgb_to_linear(codes[well] / 255.0)
    merged = hdr.radiance[well].astype(np.float64)
    for c in (0, 2):
        ours = np.median(merged[:, c] / merged[:, 1])
        theirs = np.median(frame[:, c] / frame[:, 1])
        assert abs(ours / theirs - 1) <= 0.10, ("RGB"[c], ours, theirs)


def test_default_weights_disagree_no_more_than_hat_between_overlapping_halves(memorial):
    """Merges of the shorter and the longer half (sharing the middle frame), compared where both
    measure: the default weights are no worse than hat at the median and at p95 (measured
    0.147 / 0.73 stops against hat's 0.154 / 0.74; the assumed 10 000 e- model gave 0.20 / 0.85
    and hat with it 0.196 / 0.93)."""
    bracket, response, noise = memorial
    assert MergeStage(response, noise).weighting == "noise"
    ours = subset_disagreement(bracket, response, noise, "noise")
    hat = subset_disagreement(bracket, response, noise, "hat")
    assert ours[0] <= hat[0] and ours[1] <= hat[1]
    assert np.all(np.isfinite(ours))

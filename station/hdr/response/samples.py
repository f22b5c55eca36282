"""Which pixels a response is fitted from, and the black level they sit on."""

from __future__ import annotations

import cv2
import numpy as np

from station.core.errors import StationError
from station.core.frames import Bracket

__all__ = ["DEFAULT_SAMPLES", "black_level", "select_samples"]

DEFAULT_SAMPLES = 20000


def black_level(bracket: Bracket) -> tuple[float, float, float]:
    """The code that zero exposure produces, per channel (0 unless the data show a pedestal).

    Scanned or processed images often sit on a pedestal (Memorial's darkest codes are ~17);
    fitting as if black were code 0 bends every curve near the bottom. A pixel at black
    keeps its code (within one step) between the two shortest exposures although they
    differ in exposure, so when at least 1% of pixels do that in the lowest quarter of
    the code range, the median of their codes is the black level.
    """
    first, second = (f.pixels.reshape(-1, 3).astype(np.int64) for f in bracket.frames[:2])
    quarter = bracket.frames[0].max_code // 4
    still = np.all(np.abs(second - first) <= 1, axis=1) & np.all(first < quarter, axis=1)
    if still.mean() < 0.01:
        return (0.0, 0.0, 0.0)
    return tuple(float(np.median(first[still, c])) for c in range(3))  # type: ignore[return-value]


def select_samples(bracket: Bracket, count: int, *, seed: int = 0) -> np.ndarray:
    """Flat pixel indices of up to ``count`` smooth, motion-free pixels spread over the radiance range.

    Smooth: the lowest-gradient half of the middle exposure. Motion-free: codes rise (or
    stay) with exposure in every channel, within 2% of full scale. Informative: at least two
    exposures put the pixel between 2% and 98% of full scale. Spread: candidates are
    binned by the log of their summed codes over the bracket (a proxy for radiance) into
    ``count`` equal-width bins and taken in turn from every non-empty bin, so rare
    brightness levels are sampled as well as the large uniform regions.
    """
    stack = np.stack([f.pixels.astype(np.float32) for f in bracket.frames])  # (P, H, W, 3)
    max_code = bracket.frames[0].max_code
    middle = stack[len(stack) // 2].mean(axis=-1)
    gradient = np.hypot(
        cv2.Sobel(middle, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(middle, cv2.CV_32F, 0, 1, ksize=3)
    )
    smooth = gradient.ravel() <= np.percentile(gradient, 50)
    flat = stack.reshape(len(stack), -1, 3)
    rising = np.all(np.diff(flat, axis=0) >= -0.02 * max_code, axis=(0, 2))
    level = flat.mean(axis=2)
    informative = ((level > 0.02 * max_code) & (level < 0.98 * max_code)).sum(axis=0) >= 2
    candidates = np.nonzero(smooth & rising & informative)[0]
    if candidates.size < 2:
        raise StationError("the bracket has too few smooth, still pixels to calibrate from")
    brightness = np.log1p(flat[:, candidates].sum(axis=(0, 2)))
    edges = np.linspace(brightness.min(), brightness.max() + 1e-9, count + 1)
    which = np.digitize(brightness, edges) - 1
    rng = np.random.default_rng(seed)
    shuffled = rng.permutation(candidates.size)
    order = shuffled[np.argsort(which[shuffled], kind="stable")]
    # Rank within each bin, then take rank 0 of every bin, rank 1 of every bin, ...
    starts = np.searchsorted(which[order], which[order], side="left")
    rank = np.arange(order.size) - starts
    chosen = order[np.argsort(rank, kind="stable")][:count]
    return candidates[chosen]

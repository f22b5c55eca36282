"""The cleaning of a silhouette's raw foreground, the same for every background model of
:mod:`station.subject.hull.silhouettes` (OpenCV morphology): an opening of radius ``open_px``
removes speckle, a closing of ``close_px`` fills cracks, connected components
(``cv2.connectedComponentsWithStats``) under ``min_blob_fraction`` of the image go, and holes —
background that no path of background joins to the image's border (``cv2.floodFill`` from the
border) — become subject. The bias is towards filling: a hole in one view carves a tunnel through
the hull that no other view can fill, while speckle left outside is cut away by the other views'
cones. A hole open to the image's border stays open.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["clean_silhouette"]


def clean_silhouette(
    foreground: np.ndarray,
    *,
    open_px: int,
    close_px: int,
    min_blob_fraction: float,
    fill_holes: bool,
) -> np.ndarray:
    """A raw foreground (bool (H, W)) opened, closed, rid of small blobs and with its enclosed
    holes filled (the module docstring says why), bool (H, W).

    After the opening, the rest works on the box around what is left, grown by twice the
    closing's radius and a pixel: the closing reaches no further, so the box's own edge is
    background joined to the image's border, and the result is the whole image's."""
    mask: np.ndarray = np.ascontiguousarray(foreground, dtype=bool).view(np.uint8)
    if open_px > 0:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disc(open_px))
    silhouette = np.zeros(mask.shape, bool)
    left, top, width, height = cv2.boundingRect(mask)
    if width == 0:
        return silhouette
    reach = 2 * close_px + 1
    box = (
        slice(max(top - reach, 0), min(top + height + reach, mask.shape[0])),
        slice(max(left - reach, 0), min(left + width + reach, mask.shape[1])),
    )
    part: np.ndarray = mask[box]
    if close_px > 0:
        part = cv2.morphologyEx(part, cv2.MORPH_CLOSE, _disc(close_px))
    if min_blob_fraction > 0:
        _, labels, stats, _ = cv2.connectedComponentsWithStats(part, connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= min_blob_fraction * mask.size
        keep[0] = False  # label 0 is the background
        part = keep.astype(np.uint8)[labels]
    if fill_holes:
        outside = np.pad(1 - part, 1, constant_values=1)  # a frame of background joins the border
        cv2.floodFill(outside, None, (0, 0), 0)
        part = part | outside[1:-1, 1:-1]  # not in place: the box may be a view of the input
    silhouette[box] = part.view(bool)
    return silhouette


def _disc(radius_px: int) -> np.ndarray:
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius_px + 1, 2 * radius_px + 1))

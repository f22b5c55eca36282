"""The one lat-long convention every stage and test uses.

World frame (DESIGN.md): the probe camera's frame, right-handed, +Y up, the camera
looking down −Z. A lat-long map of ``width`` × ``height`` texels maps texel centre
(column i, row j) to

    u = (i + 0.5) / width,   v = (j + 0.5) / height
    azimuth   φ = 2π (u − 0.5)      (φ = 0 is −Z, the camera's forward; φ = +π/2 is +X)
    elevation θ = π (0.5 − v)       (row 0 is the top, θ = +π/2 is +Y)
    direction d = (cos θ sin φ, sin θ, −cos θ cos φ)

so the map's centre looks where the probe camera looks (the ball's blind cone sits
there) and the left/right seam is +Z, behind the camera.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "box_centre_directions",
    "direction",
    "direction_angles",
    "directions_to_latlong",
    "latlong_directions",
    "latlong_elevations",
    "latlong_solid_angles",
    "row_edge_elevations",
    "sample_latlong",
    "uv_directions",
]


def direction(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Unit directions (…, 3) of azimuths φ and elevations θ (radians, broadcast together)."""
    ct = np.cos(theta)
    return np.stack(np.broadcast_arrays(ct * np.sin(phi), np.sin(theta), -ct * np.cos(phi)), axis=-1)


def direction_angles(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth φ in (−π, π] and elevation θ in [−π/2, π/2] of unit directions (…, 3)."""
    d = np.asarray(directions, dtype=np.float64)
    return np.arctan2(d[..., 0], -d[..., 2]), np.arcsin(np.clip(d[..., 1], -1.0, 1.0))


def uv_directions(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit directions (…, 3) at map coordinates u, v in [0, 1] (texel centre i at (i + 0.5) / width)."""
    return direction(2.0 * np.pi * (u - 0.5), np.pi * (0.5 - v))


def latlong_elevations(height: int) -> np.ndarray:
    """Elevation θ of each texel row's centre, (height,), float64, +π/2 at the top."""
    return np.pi * (0.5 - (np.arange(height) + 0.5) / height)


def latlong_directions(width: int, height: int) -> np.ndarray:
    """Unit world directions of every texel centre, shape (height, width, 3), float64."""
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    return uv_directions(u[None, :], v[:, None])


def directions_to_latlong(directions: np.ndarray, width: int, height: int) -> np.ndarray:
    """Continuous texel coordinates (x, y) of unit directions (…, 3), as OpenCV's remap wants.

    Texel centre (i, j) comes out as (i, j); x wraps in [−0.5, width − 0.5).
    """
    phi, theta = direction_angles(directions)
    x = (phi / (2.0 * np.pi) + 0.5) * width - 0.5
    y = (0.5 - theta / np.pi) * height - 0.5
    return np.stack([x, y], axis=-1)


def row_edge_elevations(rows: np.ndarray, height: int) -> np.ndarray:
    """Elevation θ of the edges above texel rows ``rows`` (row ``height`` is the bottom edge)."""
    return np.pi * (0.5 - rows / height)


def box_centre_directions(
    rows: tuple[np.ndarray, np.ndarray], columns: tuple[np.ndarray, np.ndarray], width: int, height: int
) -> np.ndarray:
    """Unit directions (M, 3) midway in elevation and azimuth through boxes of texels
    rows r0:r1 and columns c0:c1 (their edges as arrays of M)."""
    theta = 0.5 * (row_edge_elevations(rows[0], height) + row_edge_elevations(rows[1], height))
    phi = np.pi * ((columns[0] + columns[1]) / width - 1.0)  # φ = 2π(u − 0.5) at u = (c0 + c1) / 2W
    return direction(phi, theta)


def latlong_solid_angles(width: int, height: int) -> np.ndarray:
    """Exact solid angle of each texel in steradians, shape (height, width); sums to 4π."""
    edges = row_edge_elevations(np.arange(height + 1), height)
    band = np.sin(edges[:-1]) - np.sin(edges[1:])
    return np.repeat((band * 2.0 * np.pi / width)[:, None], width, axis=1)


def sample_latlong(env: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Bilinear lookup of a lat-long map (H, W, C) along directions (…, 3), wrapping in azimuth."""
    height, width = env.shape[:2]
    xy = directions_to_latlong(directions, width, height)
    x, y = xy[..., 0], np.clip(xy[..., 1], 0.0, height - 1.0)
    x0 = np.floor(x)
    y0 = np.clip(np.floor(y), 0, height - 2)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    xi0 = x0.astype(np.int64) % width
    xi1 = (xi0 + 1) % width
    yi0 = y0.astype(np.int64)
    yi1 = yi0 + 1
    top = env[yi0, xi0] * (1.0 - fx) + env[yi0, xi1] * fx
    bottom = env[yi1, xi0] * (1.0 - fx) + env[yi1, xi1] * fx
    return top * (1.0 - fy) + bottom * fy

"""Prefiltered Phong specular maps: the default specular path of the relighting.

Point lights fail sharp Phong lobes (17% nRMSE at n = 50 with 128 lights, DESIGN.md).
Instead, for each exponent n the environment is convolved with the normalised Phong lobe

    S_n(r) = (n + 1)/(2π) · ∫ L(ω) max(0, ω·r)^n dΩ

and looked up along each pixel's reflection vector r (bilinear, :func:`sample_latlong`).
Eq. 4's specular sum Σ P_i max(0, R_i·V)^n becomes 2π/(n + 1) · S_n(R_V): R_i·V = L_i·R_V,
where R_V is the view vector reflected about the normal. Like every prefiltered map it
ignores the horizon (lobe parts below the surface).

On a lat-long grid the lobe between an output row and an input row depends only on their
difference in azimuth, so the convolution is, per pair of rows, circular in azimuth: the
lobe's spectrum is computed once per exponent and map size (:class:`PhongPrefilter`), and
each new environment then costs one FFT per row and a small matrix product per frequency.
The input stays at full resolution (a sun a few texels wide must keep its place: moving
it by half a coarse texel cost 1.2% at n = 10); the output grid is the coarsest whose
texels are under an eighth of the lobe's width √(2/n) rad, capped at the map's own, and
holds the band-limited result exactly (the spectrum is cut at its Nyquist frequency and
shifted by the half-texel offset between the grids). When the lobe is narrower than half
a texel of the map, S_n is the mirror reflection L(r).
"""

from __future__ import annotations

import numpy as np

from station.core.envmap import latlong_elevations, latlong_solid_angles
from station.core.errors import StationError
from station.core.products import SpecularMap

__all__ = ["PhongPrefilter"]

TEXELS_PER_LOBE = 8.0
"""Output texels across one lobe width √(2/n): bilinear lookup stays well under 1% there."""
MIN_HEIGHT = 32


class PhongPrefilter:
    """Convolves environments of one size with the Phong lobe of one exponent."""

    def __init__(
        self, shininess: float, env_width: int = 360, env_height: int = 180, *, height: int | None = None
    ) -> None:
        """``height``: the output's rows, any number ≥ 2 (the irradiance map fixes its own,
        :mod:`station.lighting.irradiance`); None picks them from the lobe's width as above."""
        if not (np.isfinite(shininess) and shininess >= 0):
            raise StationError(f"Phong exponent {shininess} must be finite and not negative")
        if env_width != 2 * env_height:
            raise StationError(f"an environment of {env_width}×{env_height} is not 2:1")
        self.shininess = float(shininess)
        self.env_shape = (env_height, env_width)
        lobe_width = np.sqrt(2.0 / max(shininess, 1e-9))
        self.mirror = lobe_width < 0.5 * np.pi / env_height
        wanted = np.ceil(TEXELS_PER_LOBE * np.pi / lobe_width)
        self.height = env_height if self.mirror else int(np.clip(wanted, MIN_HEIGHT, env_height))
        if height is not None:
            if height < 2:
                raise StationError(f"a prefiltered map of {height} rows is too small; it needs 2 or more")
            self.mirror, self.height = False, int(height)
        if not self.mirror:
            self.spectrum = _lobe_spectrum(self.shininess, self.height, env_height)
            # Output texel centres sit half an output texel past −π, input ones half an input texel.
            frequencies = np.arange(self.spectrum.shape[0])
            offset = np.pi / (2 * self.height) - np.pi / env_width
            self.phase = np.exp(1j * frequencies * offset)[:, None, None]

    def __call__(self, radiance: np.ndarray, sequence: int = 0) -> SpecularMap:
        if radiance.shape[:2] != self.env_shape:
            raise StationError(
                f"the prefilter is for {self.env_shape[1]}×{self.env_shape[0]} maps, not "
                f"{radiance.shape[1]}×{radiance.shape[0]}"
            )
        if not np.all(np.isfinite(radiance)):
            raise StationError("the environment map holds NaN or inf radiance")
        if self.mirror:
            return SpecularMap(np.asarray(radiance, np.float32), self.shininess, sequence)
        bands = self.spectrum.shape[0]
        # Each row's FFT along a contiguous axis (a third faster than along the strided one).
        rows = np.fft.rfft(radiance.transpose(0, 2, 1).astype(np.float64), axis=2)[:, :, :bands]  # (H, 3, f)
        # Per frequency f: out[f] = K[f] @ rows[:, f], a batch of (h × H) · (H × 3) products. K is
        # real, so the real and imaginary parts go through one real product (H × 6).
        parts = np.concatenate([rows.real, rows.imag], axis=1).transpose(2, 0, 1)  # (f, H, 6)
        both = np.matmul(self.spectrum, parts)  # (f, h, 6)
        out = (both[..., :3] + 1j * both[..., 3:]) * self.phase  # (f, h, 3)
        width = 2 * self.height
        filtered = np.fft.irfft(out.transpose(1, 0, 2), n=width, axis=1)
        filtered *= (width / self.env_shape[1]) * ((self.shininess + 1.0) / (2.0 * np.pi))
        return SpecularMap(np.maximum(filtered, 0.0).astype(np.float32), self.shininess, sequence)


def _lobe_spectrum(shininess: float, out_height: int, in_height: int) -> np.ndarray:
    """The lobe's azimuthal spectrum between every output and input row: (f, h_out, h_in), real.

    K[i, j, m] = max(0, d_i(0) · d_j(m))^n Ω_j, with the output direction at azimuth 0 and
    the input texel m steps of the input grid away; the output on the input's azimuth grid is
    then Σ_j Σ_l K[i, j, k − l] L[j, l]. Only the frequencies both grids hold are kept; the
    lobe has no energy above them at TEXELS_PER_LOBE.
    """
    in_width = 2 * in_height

    def elevations(height: int) -> tuple[np.ndarray, np.ndarray]:
        theta = latlong_elevations(height)
        return np.cos(theta), np.sin(theta)

    (cos_o, sin_o), (cos_i, sin_i) = elevations(out_height), elevations(in_height)
    delta = 2.0 * np.pi * np.arange(in_width) / in_width
    cosine = (
        cos_o[:, None, None] * cos_i[None, :, None] * np.cos(delta)[None, None, :]
        + sin_o[:, None, None] * sin_i[None, :, None]
    )
    lobe = np.where(cosine > 0, np.exp(shininess * np.log(np.maximum(cosine, 1e-300))), 0.0)
    lobe *= latlong_solid_angles(in_width, in_height)[:, 0][None, :, None]
    bands = min(out_height, in_height) + 1
    # The lobe is even in azimuth (it depends on cos δ), so its spectrum is real.
    return np.fft.rfft(lobe, axis=2)[:, :, :bands].real.transpose(2, 0, 1).copy()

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

The spectrum depends only on the exponent and the two row counts, and is the prefilter's whole
start-up (0.6–1 s for a 1024×512 map at n = 20 here, 20–30 ms from the cache), so it is kept on disk
(:mod:`station.core.cache`) up to :data:`MAX_CACHED_BYTES`; the irradiance map's n = 1
spectrum (:mod:`station.lighting.irradiance`) goes the same way.
"""

from __future__ import annotations

import numpy as np

from station.core.cache import cached_arrays
from station.core.envmap import latlong_elevations, latlong_solid_angles
from station.core.errors import StationError
from station.core.products import SpecularMap

__all__ = ["PhongPrefilter", "lobe_spectrum"]

TEXELS_PER_LOBE = 8.0
"""Output texels across one lobe width √(2/n): bilinear lookup stays well under 1% there."""
MIN_HEIGHT = 32
SPECTRUM_VERSION = 1
"""The lobe spectrum's cache format; bump it whenever :func:`_lobe_spectrum` computes differently."""
MAX_CACHED_BYTES = 32 * 2**20
"""Largest spectrum kept on disk. Entries are float64 (a cached spectrum is bit-identical to a
fresh one): 9 MB for 360×180 at n = 20, 27 MB for 1024×512 at n = 20, 66 MB at n = 50; with
:data:`station.core.cache.KEEP` entries that bounds the spectra at 512 MiB. Larger ones (1024×512
maps past n ≈ 25) are computed each time."""
CHUNK_BYTES = 4 * 2**20
"""Lobe samples computed at once: a few output rows, not the whole (h_out, h_in, w_in) lobe and its
temporaries (335 MB each for 1024×512 at n = 20), whose fresh pages made a first call 2–4× slower."""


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
            self.spectrum = lobe_spectrum(self.shininess, self.height, env_height)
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


def lobe_spectrum(shininess: float, out_height: int, in_height: int) -> np.ndarray:
    """:func:`_lobe_spectrum`, from the disk cache when it was computed before and is not too
    large to keep (:data:`MAX_CACHED_BYTES`)."""
    bands = min(out_height, in_height) + 1
    if bands * out_height * in_height * np.dtype(np.float64).itemsize > MAX_CACHED_BYTES:
        return _lobe_spectrum(shininess, out_height, in_height)
    key = {
        "version": SPECTRUM_VERSION,
        "shininess": float(shininess),
        "rows": [int(out_height), int(in_height)],
        "numpy": np.__version__,  # its FFT and ufuncs decide the last bits
    }
    arrays = cached_arrays(
        "phong-spectrum", key, lambda: {"spectrum": _lobe_spectrum(shininess, out_height, in_height)}
    )
    return arrays["spectrum"]


def _lobe_spectrum(shininess: float, out_height: int, in_height: int) -> np.ndarray:
    """The lobe's azimuthal spectrum between every output and input row: (f, h_out, h_in), real.

    K[i, j, m] = max(0, d_i(0) · d_j(m))^n Ω_j, with the output direction at azimuth 0 and
    the input texel m steps of the input grid away; the output on the input's azimuth grid is
    then Σ_j Σ_l K[i, j, k − l] L[j, l]. Only the frequencies both grids hold are kept; the
    lobe has no energy above them at TEXELS_PER_LOBE. The output rows go a few at a time
    (:data:`CHUNK_BYTES`); each row's values are the same as computed all at once.
    """
    in_width = 2 * in_height
    theta_o, theta_i = latlong_elevations(out_height), latlong_elevations(in_height)
    cos_o, sin_o = np.cos(theta_o)[:, None, None], np.sin(theta_o)[:, None, None]
    cos_i, sin_i = np.cos(theta_i)[None, :, None], np.sin(theta_i)[None, :, None]
    cos_delta = np.cos(2.0 * np.pi * np.arange(in_width) / in_width)[None, None, :]
    solid_angles = latlong_solid_angles(in_width, in_height)[:, 0][None, :, None]
    bands = min(out_height, in_height) + 1
    spectrum = np.empty((bands, out_height, in_height))
    rows = max(1, CHUNK_BYTES // (in_height * in_width * np.dtype(np.float64).itemsize))
    for start in range(0, out_height, rows):
        block = slice(start, start + rows)
        cosine = cos_o[block] * cos_i * cos_delta + sin_o[block] * sin_i
        lobe = np.where(cosine > 0, np.exp(shininess * np.log(np.maximum(cosine, 1e-300))), 0.0)
        lobe *= solid_angles
        # The lobe is even in azimuth (it depends on cos δ), so its spectrum is real.
        spectrum[:, block] = np.fft.rfft(lobe, axis=2)[:, :, :bands].real.transpose(2, 0, 1)
    return spectrum

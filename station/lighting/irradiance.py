"""The diffuse irradiance map: the default diffuse path of the relighting.

Irradiance E(n) = ∫ L(ω) max(0, ω·n) dΩ is the Phong lobe integral of exponent 1, so the
map is :class:`~station.lighting.specular.PhongPrefilter`'s azimuthal-FFT convolution with
n = 1, times π (that prefilter holds (n + 1)/2π · the integral). Every texel of the
environment takes part, whatever the light count, so what is left is the lookup's error:
0.04–0.16% on the 8 real probes and the fakes, where 128 median-cut lights were 0.24–1.31%
(``station report``'s ``real_probes`` sweep, ``station bench lights``). The cosine lobe ends at the
horizon, so, unlike a sharp Phong lobe, nothing below the surface is counted.

The map is looked up by the normal in the probe's frame (bilinear). Its size is fixed,
:data:`IRRADIANCE_ROWS` rows whatever the environment's, so the OpenCL program that reads it
(``relight.cl``, ``DIFFUSE`` 3) is built once: the output rows are computed exactly from the
input's, coarser or finer.
"""

from __future__ import annotations

import numpy as np

from station.lighting.specular import PhongPrefilter

__all__ = ["IRRADIANCE_ROWS", "IrradiancePrefilter"]

IRRADIANCE_ROWS = 48
"""Rows of the irradiance map (96×48, 3.75° texels). The bilinear lookup's nRMSE against the
all-texel integral at 2000 random normals, worst of the 8 real probes and the fakes at 360×180:
0.31% at 32 rows (1.1 ms), 0.22% at 40 (1.4 ms), 0.16% at 48 (1.5 ms), 0.11% at 64 (2.4 ms)."""


class IrradiancePrefilter:
    """Environments of one size → their irradiance maps (IRRADIANCE_ROWS, 2·IRRADIANCE_ROWS, 3)
    float32, E(n) along each texel's direction."""

    def __init__(self, env_width: int = 360, env_height: int = 180) -> None:
        self.lobe = PhongPrefilter(1.0, env_width, env_height, height=IRRADIANCE_ROWS)

    @property
    def env_shape(self) -> tuple[int, int]:
        """(height, width) of the environments this prefilter takes."""
        return self.lobe.env_shape

    def __call__(self, radiance: np.ndarray) -> np.ndarray:
        lobe = self.lobe(radiance).radiance
        lobe *= np.float32(np.pi)  # (n + 1)/2π = 1/π at n = 1
        return lobe

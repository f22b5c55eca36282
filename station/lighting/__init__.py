"""From an environment map to what the relighting needs: point lights (sampled, then culled
for the material), the irradiance map (the default diffuse path), SH9 coefficients and
prefiltered Phong specular maps."""

"""From an environment map to what the relighting needs: point lights (sampled, then culled
for the material), SH9 coefficients and prefiltered Phong specular maps."""

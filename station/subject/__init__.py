"""Site B's stages: the subject's normals, the Phong relighting of eq. 4 and the tone map."""

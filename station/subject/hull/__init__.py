"""The image-based visual hull (Matusik et al. 2000), the paper's Site B input: silhouettes from
a calibrated rig, the hull's depth in a virtual camera, and the texture blended from the views."""

"""The types and conventions every layer shares: frames, products, errors, the lat-long map,
image files, calibrations, light sets, materials and the mirror ball's geometry.

Nothing here imports another part of the station; everything else may import this.
"""

"""Station: a capture station for real-time image-based relighting.

Data flows one way: driver → Bracket → HDR radiance → environment map → lights
→ (with depth → normals) → relit frame → wall outputs.
"""

__version__ = "0.1.0"

"""Station: a capture station for real-time image-based relighting.

Data flows one way: driver → Bracket → HDR radiance → environment map → lights
→ (with depth → normals) → relit frame → wall outputs. The sub-packages are the layers,
from :mod:`station.core` (what every layer shares) up to :mod:`station.cli`.
"""

__version__ = "0.1.0"

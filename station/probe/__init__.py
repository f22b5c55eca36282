"""The mirror ball: its outline in a probe image and the exact unwrap into a lat-long map."""

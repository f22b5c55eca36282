"""Site A's first stages: the camera's response (:mod:`station.hdr.response`), the bracket
checks and the merge of a bracket into HDR radiance."""

"""A Site A that moves, measured against the fake camera's truth over time: the simulated
lighting thread (:mod:`.simulate`), the wall and its truth (:mod:`.wall`), the figures
(:mod:`.measures`) and the scenes and presets crossed (:mod:`.cases`), for
``station bench dynamics`` and the report's dynamics section."""

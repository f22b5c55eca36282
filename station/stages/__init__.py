"""Pipeline stages, one module each, in data-flow order:

merge (Bracket → HdrImage) → unwrap (HdrImage → EnvironmentMap) → lights
(EnvironmentMap → LightSet); normals (SubjectFrame → NormalMap) → relight
(NormalMap, SubjectFrame, LightSet → RelitFrame).

Each stage is a small object built once from its settings and called per frame.
Stages never import drivers.
"""

"""CLIP relevancy maps (paper Sec. III-A): textual (Eq. 1), crop retrieval (Eq. 2), visual (Eq. 3).

Kept import-light on purpose: import the submodules you need (``gem_lite.relevancy.patches``,
``.textual``, ``.visual``, ``.multiview``, ``.language``, ``.extractor``, ``.metrics``); the CLIP
models themselves are in ``gem_lite.clip``.
"""

"""The two-site split: Site A publishes each new lighting over ZeroMQ, Site B relights with the
newest one it received.

    Site A: camera → LightingWorker → LightingPublisher (XPUB, CURVE server) ──tcp──┐
    Site B: LightingSubscriber (SUB, CURVE client) → RemoteLightingWorker → shading → walls

:mod:`.endpoints` says which addresses need keys, :mod:`.keys` makes and loads them,
:mod:`.sockets` holds what both ends set on their sockets (heartbeats, the connection monitor),
:mod:`.publisher` and :mod:`.subscriber` are the two ends, :mod:`.remote_worker` turns received
messages into the lighting Site B shades with, and :mod:`.publish_session` is ``station publish``.
The message itself is :mod:`station.core.lighting_message`.
"""

"""Two sites on loopback (issue 17): what splitting the loop at the lighting costs, and Site B under faults.

``station bench sites`` prints seven tables.

    station bench sites [--repeats 3] [--quick] [--seconds 10]

Every site is a process of its own on this machine: Site A is ``station publish`` and Site B
``station run --lighting tcp://127.0.0.1:PORT`` into ``null:``, with CURVE keys from
:func:`~station.loop.sites.keys.make_keys`, both replaying the bundled fixture. They share this
machine's cores, so a remote run here costs both halves' work on one machine plus the transport.
Site A lights every bracket afresh (``[lights] reuse_threshold = 0``, a bracket every 0.3 s), so
each bracket is a new lighting message, never a confirm. The tables:

1. lighting latency: Site A's capture to the first Site B frame shaded with that lighting done
   (Site B's summary, ``lighting_latency_ms``; one clock, ``time.time()``), split into Site A's
   part (its merge, unwrap, lights and specular medians) and the rest (encode, transport, the
   wait for Site B's next frame and that frame); with the one-process loop beside it;
2. bytes per update for each payload (``maps``, ``env``) and maps dtype, from
   :func:`~station.core.lighting_message.encode_lighting` on the fixture's real lighting, with
   the encode and decode times and Site B's extra work for ``env``
   (:class:`~station.loop.sites.remote_worker.LightingCompletion`);
3. the update rate one core of Site A sustains: a full update (merge → specular, encode, publish
   to one subscriber process that acknowledges it), and publishing a ready lighting alone;
4. Site B's fps and frame latency with remote lighting against local (``--camera``), the same
   subject, wall and seconds, the two taking turns ``--repeats`` times;
5. CURVE against plain TCP: a publisher and a subscriber process pass 500 real lightings one
   at a time; the CPU time per MB at each end (``getrusage`` in each process);
6. fan-out to 1, 4 and 16 subscriber processes at 5 lightings a second: the publisher's CPU and
   the latency p99 from its send to each subscriber's decode done;
7. faults: Site A killed and restarted under a running Site B; a 5 s network stall through a
   proxy that holds what it is sent (:class:`HoldingProxy`); a subscriber and a publisher
   holding the wrong key.

Parts 1 and 4 come from the same runs (10 s each, ``--seconds``). The whole takes about three
minutes here; ``--quick`` (about a minute) shortens every part for a smoke test: 4 s runs, one of
each, 100 messages, 1 and 4 subscribers, a 2.5 s stall with heartbeats of 0.25 s. The
benchmark's own publishers and subscribers (parts 3, 5, 6 and 7) are this package run with a
hidden ``--child ROLE``; every process it starts is stopped when it ends, whatever happened. No
figure here is asserted: the tables report.

The package, one job a module: :mod:`.run` is the command line and the order of the parts
(``python -m station.bench.sites`` runs it, :mod:`.__main__`); :mod:`.plan` says how long and
how often each part runs; :mod:`.processes` starts and stops the processes, :mod:`.launch`
builds their command lines (Site A, Site B, the child roles), and :mod:`.shared` holds the small
helpers the parts share. The parts: :mod:`.site_b_runs` (the runs of parts 1 and 4),
:mod:`.latency` (1), :mod:`.payload` (2), :mod:`.update_rate` (3), :mod:`.remote_local` (4),
:mod:`.curve` (5), :mod:`.fanout` (6), and :mod:`.faults` (7: :mod:`.kill_fault`,
:mod:`.stall_fault` through the :mod:`.proxy`, :mod:`.key_faults`, judged by
:mod:`.fault_checks`). The child roles: :mod:`.roles` runs one of :mod:`.subscriber_role`,
:mod:`.publisher_role` and :mod:`.updates_role`, which write their records through
:mod:`.role_io`.
"""

from __future__ import annotations

from station.bench.sites.payload import bytes_per_update, bytes_rows, fixture_lighting
from station.bench.sites.plan import Plan
from station.bench.sites.proxy import HoldingProxy
from station.bench.sites.run import main, measure

__all__ = [
    "HoldingProxy",
    "Plan",
    "bytes_per_update",
    "bytes_rows",
    "fixture_lighting",
    "main",
    "measure",
]

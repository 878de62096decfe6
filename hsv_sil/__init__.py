"""Orchestration of the suite: SIL runs, replay and controller verification, the ``hsv`` tool.

The top layer: it starts and supervises the nodes (:mod:`hsv_sil.suite`,
:mod:`hsv_sil.inproc`, :mod:`hsv_sil.processes`), replays recordings
(:mod:`hsv_sil.replay`), re-verifies the controller against one
(:mod:`hsv_sil.verify`) and offers all of it on the command line
(:mod:`hsv_sil.cli`, started through :mod:`hsv_sil.entry`). Nothing below imports it.
This package's ``__init__`` imports nothing, so that the entry points start fast.
"""

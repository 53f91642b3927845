"""Stages of ``python -m rom reproduce``.

A stage is a module here with ``TITLE`` and ``run(ctx) -> dict``.  ``run``
writes its figures under ``ctx.out``, may read/write shared artefacts in
``ctx.artifacts`` (e.g. the virtual articles for later stages), appends
markdown to ``ctx.report`` and returns the keys it adds to ``summary.json``
(merged recursively).  ``ctx.quick`` asks for the CI-sized variant.
"""

"""A progress meter that works inside jit (host callback every few percent)."""

from __future__ import annotations

import jax

_bars: dict = {}


def _update(k, total):
    from tqdm.auto import tqdm

    k = int(k)
    total = int(total)
    bar = _bars.get(total)
    if bar is None or k == 0:
        if bar is not None:
            bar.close()
        bar = _bars[total] = tqdm(total=total, unit="sample", leave=False)
    bar.n = k + 1
    bar.refresh()
    if k + 1 >= total:
        bar.close()
        _bars.pop(total, None)


def progress_callback(k, total: int):
    """Report progress of interval k out of total, about every 2 %."""
    every = max(1, total // 50)
    pred = (k % every == 0) | (k == total - 1)
    jax.lax.cond(
        pred,
        lambda kk: jax.debug.callback(_update, kk, total, ordered=True),
        lambda kk: None,
        k,
    )

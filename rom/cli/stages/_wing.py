"""The wing ROM the flight and gust stages use: the identified one, with a guarded stand-in fallback.

Shared by :mod:`.flight` and :mod:`.gust`.  The static-identification stage
puts the identified wing ROM in ``ctx.artifacts["wing_rom"]``.  If it is
missing or lacks the load DOFs, or if the study run with it fails (``ok``
returns False), the study is run again with the documented stand-in wing
ROM (``rom.aero.standin_wing_rom``) and the fallback is reported: the
``source`` becomes ``"stand-in"`` and ``note`` says why.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

IDENTIFIED = "identified"
STAND_IN = "stand-in"


@dataclass
class WingRun:
    """Outcome of :func:`run_with_wing`.

    ``result``: what ``study`` returned for the wing that is reported;
    ``source``: "identified" or "stand-in"; ``wing``: a one-line description;
    ``note``: markdown explaining a fallback ("" when none); ``failed``: the
    identified wing's result when it failed and the stand-in was used, else None.
    """

    result: Any
    source: str
    wing: str
    note: str
    failed: Any = None

    @property
    def fell_back(self) -> bool:
        return self.failed is not None


def identified_wing(ctx):
    """(ROM or None, description): the static-identification stage's wing ROM if the flight coupling can use it."""
    import rom

    wing = ctx.artifacts.get("wing_rom")
    if wing is None:
        return None, "stand-in wing ROM (rom.aero.standin_wing_rom): no identified wing ROM in this run"
    try:
        rom.aero.check_wing_model(wing)
    except ValueError as exc:
        ctx.log(f"wing_rom artefact unusable ({exc}); using the stand-in")
        return None, "stand-in wing ROM (rom.aero.standin_wing_rom): the identified ROM lacks the load DOFs"
    label = wing.meta.get("label") or "identified wing ROM"
    return wing, f"identified wing ROM (static-identification stage): {label}"


def run_with_wing(ctx, what: str, study: Callable, ok: Callable, why: Callable) -> WingRun:
    """Run ``study(wing)`` with the identified wing; if ``ok(result)`` is False, again with the stand-in.

    ``study(None)`` means the stand-in wing.  ``why(result)`` describes a failed result (one line).
    ``what`` names the study in the log and the note ("mission", "gust sweep").
    """
    wing, description = identified_wing(ctx)
    result = study(wing)
    if wing is None:
        return WingRun(result, STAND_IN, description, "")
    if ok(result):
        return WingRun(result, IDENTIFIED, description, "")
    reason = why(result)
    ctx.log(f"identified wing ROM failed in the {what} ({reason}); repeating it with the stand-in wing ROM")
    note = (f"**Fallback:** the identified wing ROM failed in the {what} ({reason}). The numbers below are "
            f"from the stand-in wing ROM (rom.aero.standin_wing_rom); the failed run is written beside "
            f"them (suffix _identified).\n\n")
    return WingRun(study(None), STAND_IN, "stand-in wing ROM (fallback, see the note)", note, failed=result)

"""The browser operator console (see console.py); parts with one job each: gate (who may
connect), control (lock, action slot, guarded callbacks), worker, settings, trial_ops, pages and
panel (one per client), picture (what is drawn), status (the strip and banner), view (the 2D
camera view shared with the replay viewer)."""

from .console import Console
from .gate import access_token, page_url

__all__ = ["Console", "access_token", "page_url"]

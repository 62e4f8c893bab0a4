"""Reviewing saved sessions: steps (what one step shows), the viser viewer, the HTML export."""

from .export import export_html
from .steps import ReplayStep, render_step, session_title
from .viewer import ReplayViewer

__all__ = ["ReplayStep", "ReplayViewer", "export_html", "render_step", "session_title"]

"""Rendering: GL backend choice, cameras, overlays, frames from state, MP4 videos."""

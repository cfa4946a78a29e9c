"""botgui in the browser: an aiohttp server that talks LCM and a canvas page that draws it.

Entry point for other commands: :func:`botlab.gui.server.start_in_thread` (beside a lockstep
simulation paced by :class:`botlab.runtime.pacing.PacedRunner`, on a live bus, or on a log).
"""

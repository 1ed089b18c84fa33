"""Warp kernels and ``@wp.func``s of sdfdem, one module per pipeline stage; nothing else lives here.

Installed as ``sdfdem.kernels``. Orchestration (buffers, launches, graph capture) is in ``sdfdem``.
"""

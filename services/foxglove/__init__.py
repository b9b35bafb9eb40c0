"""Foxglove bridge: the bus live in Foxglove over the ``foxglove-sdk`` WebSocket server, and the
operator's two commands (``operator/cmd``, ``safety/estop``) back from a panel
(docs/foxglove.md)."""

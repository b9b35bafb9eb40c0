"""Safety supervisor service (``tdacm run safety``)."""

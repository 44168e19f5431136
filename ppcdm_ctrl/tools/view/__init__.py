"""``ppcdm view``: the live operator page, served from the daemon's stream (``docs/view.md``)."""

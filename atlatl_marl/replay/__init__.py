"""Recorded games: the record format, the browser viewer, and logs of the Atlatl engine."""

"""Sharing a count out: one rule for every place that splits work or games into parts.

The lockstep env splits its games among board sizes, the teacher its labels among rounds and
chunks, the warm start its demonstrations among sizes; seeds and label counts depend on the
split, so all of them use this one function.
"""

from __future__ import annotations


def split_evenly(total: int, parts: int) -> list[int]:
    """``total`` split into ``parts`` counts as equal as can be, the first ones one larger."""
    return [total // parts + (i < total % parts) for i in range(parts)]


__all__ = ["split_evenly"]

"""Making a value of a checked frozen dataclass without running its checks, for hot paths only.

Several per-tick values (the inverse dynamics' terms and QP, the kinematics, a measured state, the wrench
estimate, targets with a new wrench) are built from arrays whose shapes the code that makes them
guarantees. Their ``__post_init__`` checks are for values from elsewhere; on the 400 Hz path the producers
use :func:`trusted` and say in a comment why the checks hold.
"""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T")


def trusted(cls: type[T], **fields: object) -> T:
    """An instance of the frozen dataclass ``cls``, every field given by name, without ``__post_init__``.

    Only for values whose shapes and types the calling code guarantees (say so where it is called); values
    from elsewhere are constructed, so checked.
    """
    instance = object.__new__(cls)
    instance.__dict__.update(fields)
    return instance

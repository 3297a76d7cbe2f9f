"""The one error type of the wire contract.

Every decoder in :mod:`proto` raises :class:`WireError` (and nothing else) on bad bytes,
so a network shell can count the failure by ``cause`` and drop the message.
"""

from __future__ import annotations


class WireError(ValueError):
    """Bad input from the wire: malformed bytes, wrong schema, wrong shape, out of limits.

    ``cause`` is a short stable tag (``"malformed"``, ``"schema"``, ``"kind"``, ``"type"``,
    ``"shape"``, ``"non_finite"``, ``"range"``, ``"size"``, ``"signature"``, ``"stale"``,
    ``"replay"``, ``"params"``) used by the services to count failures per cause.
    """

    def __init__(self, message: str, cause: str = "malformed") -> None:
        super().__init__(message)
        self.cause = cause

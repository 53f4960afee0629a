"""How a JAKA controller writes replies and status packets (key order, separators, string codes)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

_SEPARATORS = (", ", ": ")


def encode_reply(
    error_code: str, error_msg: str, cmd_name: str | None, data: Mapping[str, Any] | None = None
) -> bytes:
    """``{"errorCode": ..., "errorMsg": ..., "cmdName": ..., **data}``; ``cmd_name`` None omits it."""
    reply: dict[str, Any] = {"errorCode": error_code, "errorMsg": error_msg}
    if cmd_name is not None:
        reply["cmdName"] = cmd_name
    reply.update(data or {})
    return json.dumps(reply, separators=_SEPARATORS).encode()


def encode_status(fields: Mapping[str, Any]) -> bytes:
    """A status packet ``{"len": N, ...fields}`` where N is the packet's own length in bytes."""
    body = json.dumps(dict(fields), separators=_SEPARATORS)[1:]
    length = 0
    while True:
        packet = f'{{"len": {length}, {body}'
        if len(packet.encode()) == length:
            return packet.encode()
        length = len(packet.encode())

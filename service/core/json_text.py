"""JSON text parsed with one kind of failure, ``json.JSONDecodeError`` (a ``ValueError``).

``json.loads`` raises ``RecursionError`` on arrays or objects nested deeper than Python's recursion
limit (``"[" * 100_000``): a few hundred kilobytes of upload would otherwise escape every
``except ValueError`` that guards a user's document.
"""

from __future__ import annotations

import json
from typing import Any, Union


def parse_json(text: Union[str, bytes]) -> Any:
    """``json.loads(text)``; nesting too deep for the parser is a ``json.JSONDecodeError`` as well."""
    try:
        return json.loads(text)
    except RecursionError:
        document = text if isinstance(text, str) else text.decode("utf-8", errors="replace")
        raise json.JSONDecodeError("nested too deeply", document, 0) from None

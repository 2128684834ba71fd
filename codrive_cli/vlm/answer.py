"""Extract the delimited answer from a model's reply: `####[[v, r], ...]` (dispatch) or `####[[id, ...], ...]`
(grouping). Tolerant of formatting (spaces, new lines, code fences, markdown emphasis, tuples, quotes,
V/R prefixes, trailing prose); strict about the delimiter and the structure. Linear time in the reply length.
"""

from __future__ import annotations

import json
import re

DELIMITER = "####"
_ID_PREFIX = re.compile(r"""["']?\b[VvRr](?:eh(?:icle)?|eq(?:uest)?)?[ _#-]?(\d+)\b["']?""")
_ALLOWED = re.compile(r"^[\[\]\d,\s\-]*$")
_LEAD = re.compile(r"[\s*`:=#]*(?:json)?[\s*`:=#]*", re.IGNORECASE)  # "#### ```json\n[...]", "**####:** [...]"
_MAX_CANDIDATES = 8  # delimiters followed by a bracket that are tried, last first
_LEAD_WINDOW = 40  # characters of decoration allowed between the delimiter and the list (keeps parsing linear)


class AnswerError(ValueError):
    """The reply holds no usable answer; the message says why (it becomes the fallback reason)."""


def _bracketed(text: str, start: int) -> str | None:
    """The balanced bracket expression opening at text[start], round brackets read as square; None if unclosed."""
    depth = 0
    for i in range(start, len(text)):
        c = text[i]
        if c in "[(":
            depth += 1
        elif c in "])":
            depth -= 1
            if depth == 0:
                return text[start:i + 1].replace("(", "[").replace(")", "]")
    return None


def _normalise(expr: str) -> str:
    expr = _ID_PREFIX.sub(r"\1", expr)
    return expr.replace("'", "").replace('"', "")


def _list_at(reply: str, start: int):
    expr = _bracketed(reply, start)
    if expr is None:
        raise AnswerError("unbalanced brackets after the delimiter")
    expr = _normalise(expr)
    if not _ALLOWED.match(expr):
        raise AnswerError(f"answer is not a list of integer ids: {expr[:80]!r}")
    try:
        return json.loads(expr)
    except json.JSONDecodeError as exc:
        raise AnswerError(f"answer is not valid list syntax ({exc.msg}): {expr[:80]!r}") from None
    except RecursionError:
        raise AnswerError("answer is nested too deeply") from None


def extract_list(reply: str):
    """The list after the last delimiter that is followed by a well-formed one. Raises AnswerError.

    Earlier delimiters are tried when the last one is not usable (a model that restates the answer format
    after its answer); the error reported is the one of the last delimiter.
    """
    if not isinstance(reply, str) or not reply.strip():
        raise AnswerError("empty answer")
    position = reply.rfind(DELIMITER)
    if position < 0:
        raise AnswerError(f"no '{DELIMITER}' delimiter in the answer")
    first_error, tried = None, 0
    while position >= 0 and tried < _MAX_CANDIDATES:
        start = position + len(DELIMITER)
        start = _LEAD.match(reply, start, min(len(reply), start + _LEAD_WINDOW)).end()
        if reply[start:start + 1] in ("[", "("):
            tried += 1
            try:
                return _list_at(reply, start)
            except AnswerError as exc:
                first_error = first_error or exc
        position = reply.rfind(DELIMITER, 0, position)
    raise first_error or AnswerError(f"no list after the '{DELIMITER}' delimiter")


def _as_int(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise AnswerError(f"id {value!r} is not an integer")
    return value


def parse_pairs(reply: str) -> list[list[int]]:
    """Dispatch answer -> [[vehicle_id, request_id], ...] (may be empty). Raises AnswerError."""
    value = extract_list(reply)
    if len(value) == 2 and all(isinstance(v, int) for v in value):
        value = [value]  # "####[3, 7]": a single pair without the outer brackets
    pairs = []
    for item in value:
        if not isinstance(item, list) or len(item) != 2:
            raise AnswerError(f"{item!r} is not a [vehicle_id, request_id] pair")
        pairs.append([_as_int(item[0]), _as_int(item[1])])
    return pairs


def parse_groups(reply: str) -> list[list[int]]:
    """Grouping answer -> [[vehicle_id, ...], ...] (may be empty: everyone alone). Raises AnswerError."""
    value = extract_list(reply)
    if value and all(isinstance(v, int) for v in value):
        value = [value]
    groups = []
    for item in value:
        if not isinstance(item, list):
            raise AnswerError(f"{item!r} is not a list of vehicle ids")
        groups.append([_as_int(v) for v in item])
    return groups


def parse_pooled(reply: str) -> list[list[int]]:
    """Pooled dispatch answer -> [[vehicle_id, request_id, ...], ...] (may be empty): each vehicle with the
    waiting requests it should add to its schedule (the pairs format is the one-request case). Raises AnswerError."""
    value = extract_list(reply)
    if len(value) >= 2 and all(isinstance(v, int) for v in value):
        value = [value]  # "####[3, 7, 8]": one vehicle without the outer brackets
    entries = []
    for item in value:
        if not isinstance(item, list) or len(item) < 2:
            raise AnswerError(f"{item!r} is not a [vehicle_id, request_id, ...] list")
        entries.append([_as_int(v) for v in item])
    return entries

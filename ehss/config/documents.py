"""The JSON files ehss writes and reads back (provenance, run summaries, size reports,
manifests, a sweep's definition), checked against a JSON Schema before anything reads a
value from them: a folder that was edited or damaged is one error naming the file and the
place in it, never a traceback.

:func:`checked` validates a parsed document (:func:`ehss.config.files.read_json` parses it with
deep nesting and oversized integers refused); the message names the JSON path and what was
expected there (cut to 80 characters), and quotes none of the document's values.
"""

from __future__ import annotations

from typing import Any, Mapping

import jsonschema

from .errors import InputFileError

HEX64 = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
PLAIN_NAME = {"type": "string", "pattern": r"^[A-Za-z0-9_][A-Za-z0-9._-]{0,254}$"}
NUMBER_OR_NULL = {"type": ["number", "null"]}


def _what_was_wrong(err: jsonschema.ValidationError) -> str:
    if err.validator == "type":
        want = err.validator_value
        return f"expected {' or '.join(want) if isinstance(want, list) else want}"
    if err.validator == "required":
        missing = [k for k in err.validator_value if isinstance(err.instance, dict)
                   and k not in err.instance]
        return f"missing the key {missing[0]!r}" if missing else "a required key is missing"
    if err.validator in ("pattern", "enum", "const"):
        return "a value that is not allowed there"
    if err.validator == "additionalProperties":
        return "a key that is not allowed there"
    return f"fails the {err.validator!r} rule of its schema"


def checked(doc: Any, schema: Mapping[str, Any], where: str, what: str) -> Any:
    """``doc`` if it matches ``schema``; otherwise an :class:`InputFileError` for ``where``
    saying it is not ``what`` (e.g. "a provenance record of ehss") and where it differs."""
    try:
        err = jsonschema.exceptions.best_match(
            jsonschema.Draft202012Validator(schema).iter_errors(doc))
    except RecursionError:
        raise InputFileError(where, f"not {what}: nested too deeply") from None
    if err is None:
        return doc
    place = err.json_path if err.json_path != "$" else "the document"
    place = place if len(place) <= 80 else place[:77] + "..."
    raise InputFileError(where, f"not {what}: {place}: {_what_was_wrong(err)}")

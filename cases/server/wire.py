"""The wire format of BOPTEST's web server: request parameters, JSON payloads and responses.

Flask is imported inside the functions that build responses, so that importing
:mod:`cases.server` stays free of web dependencies.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from cases.emulators.base import BOPTEST_VERSION

if TYPE_CHECKING:
    from flask import Response

__all__ = ["BOPTEST_VERSION", "BodyError", "envelope", "express_404", "invalid_testid", "jsonable",
           "parse_params", "plain_json", "point_names", "text"]


class BodyError(Exception):
    """The request body could not be parsed (Express ``body-parser`` answers 400)."""


def jsonable(obj: Any) -> Any:
    """Convert a payload to plain JSON types; non-finite floats become ``None`` (like Node)."""
    if obj is None or isinstance(obj, (str, bool, int)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    tolist = getattr(obj, "tolist", None)  # numpy scalars and arrays, without importing numpy
    if callable(tolist):
        return jsonable(tolist())
    if isinstance(obj, (set, frozenset)):
        return [jsonable(v) for v in sorted(obj, key=str)]
    return str(obj)


def parse_params(request: Any) -> Any:
    """Return the request parameters as BOPTEST's web server would see them.

    JSON bodies (``application/json``) are parsed accepting ``Infinity``/``-Infinity``/``NaN``;
    form-urlencoded bodies give strings (a repeated key or ``key[]`` gives a list); any other or
    missing content type gives an empty dict.
    """
    mimetype = request.mimetype or ""
    if mimetype == "application/json" or mimetype.endswith("+json"):
        raw = request.get_data(cache=True, as_text=True)
        if not raw.strip():
            return {}
        try:
            return json.loads(raw)
        except ValueError as exc:
            raise BodyError(f"SyntaxError: {exc}") from exc
    if mimetype == "application/x-www-form-urlencoded":
        out: dict[str, Any] = {}
        for key in request.form.keys():
            values = request.form.getlist(key)
            if key.endswith("[]"):
                out[key[:-2]] = list(values)
            else:
                out[key] = list(values) if len(values) > 1 else values[0]
        return out
    return {}


def point_names(value: Any) -> Any:
    """Wrap a single point name into a list, as BOPTEST's web server does."""
    return [value] if isinstance(value, str) else value


def envelope(status: int, message: str, payload: Any) -> Response:
    """BOPTEST's ``{"status", "message", "payload"}`` answer; the HTTP status is ``status``."""
    from flask import Response

    body = json.dumps({"status": status, "message": message, "payload": jsonable(payload)}, allow_nan=False)
    http = status if 100 <= status <= 599 else 500
    return Response(body, status=http, mimetype="application/json")


def plain_json(obj: Any, status: int = 200) -> Response:
    """Return a JSON answer without the envelope (``/testcases``, ``/select``, ``/status``)."""
    from flask import Response

    return Response(json.dumps(jsonable(obj), allow_nan=False), status=status, mimetype="application/json")


def text(body: str, status: int) -> Response:
    """Return a plain-text answer (Express's ``res.send`` of a string)."""
    from flask import Response

    return Response(body, status=status, mimetype="text/plain")


def invalid_testid(testid: str) -> Response:
    """Return the express-validator body of an unknown or expired test id (400)."""
    return plain_json(
        {"errors": [{"value": testid, "msg": f"Invalid testid: {testid}", "param": "testid", "location": "params"}]},
        400,
    )


def express_404(method: str, path: str) -> Response:
    """Express's default HTML page for an unknown route."""
    from flask import Response

    body = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>Error</title>\n</head>\n<body>\n<pre>Cannot {method} {html.escape(path)}</pre>\n"
        "</body>\n</html>\n"
    )
    return Response(body, status=404, mimetype="text/html")

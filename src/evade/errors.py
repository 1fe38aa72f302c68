"""Exception types of the public API."""

from __future__ import annotations


class EvadeError(Exception):
    """Base class of every error ``evade`` raises on purpose."""


def real_number(field: str, value) -> float:
    """``value`` as a float, or :class:`ConfigError` if it is not a real number (bools too)."""
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(field, f"must be a real number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise ConfigError(field, "must be a real number, got an integer too large for a "
                                 "float") from None


def close_key_hint(key, known, *, list_known: bool = True) -> str:
    """A hint for a mistyped ``key``, to append to an "unknown key" reason.

    `` (did you mean X?)`` names the known key closest to ``key`` (by
    :func:`difflib.get_close_matches`, or one that contains ``key`` or is contained in
    it); when none is close, `` (known here: a, b, ...)`` lists them all (unless
    ``list_known`` is false). Empty when ``known`` is empty or nothing is close and
    nothing is to be listed.
    """
    import difflib

    key = str(key)
    known = sorted(str(k) for k in known)
    if not known:
        return ""
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    if not close and len(key) >= 3:  # a containing key, not for a letter or two
        close = [k for k in known if key in k or k in key][:1]
    if close:
        return f" (did you mean {close[0]}?)"
    return f" (known here: {', '.join(known)})" if list_known else ""


def unknown_name(kind: str, name, known) -> str:
    """The reason for an unknown ``name`` of a ``kind`` (``"strategy"``, ``"profile"``):
    ``unknown kind 'name' (did you mean X?) (known: a, b)``, with the hint only when a
    known name is near (:func:`close_key_hint`, on the name in lower case) and ``known``
    listed in its own order."""
    known = [str(k) for k in known]
    hint = close_key_hint(str(name).strip().lower(), known, list_known=False)
    return f"unknown {kind} {name!r}{hint} (known: {', '.join(known)})"


def _models_in(annotation) -> list:
    """The pydantic models an annotation holds, through Annotated, unions, lists and
    tuples."""
    import typing

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [model for arg in typing.get_args(annotation) for model in _models_in(arg)]


def known_keys(annotation, path) -> list[str]:
    """The field names allowed at ``path`` (a pydantic validation error's location less
    its last part) inside the schema ``annotation`` (a model, or a type holding models);
    empty when the path cannot be followed."""
    import typing

    models = _models_in(annotation)
    for part in path:
        if isinstance(part, int):
            continue  # a list index: the item models are already the candidates
        found = []
        for candidate in models:
            if part in candidate.model_fields:
                found += _models_in(candidate.model_fields[part].annotation)
            elif "kind" in candidate.model_fields and \
                    typing.get_args(candidate.model_fields["kind"].annotation) == (part,):
                found.append(candidate)  # a discriminated union's tag (motion segments)
        models = found
    return sorted({name for candidate in models for name in candidate.model_fields})


class ConfigError(EvadeError, ValueError):
    """A setting, scenario file or argument is invalid.

    The message is one line that names the offending field and the reason.
    """

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

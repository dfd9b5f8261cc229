"""Field helpers of the typed Micro-Modem sentences (:mod:`.sentences`, :mod:`.protocol`):
field counts, one field decoded with its position and name in any error, a layout of named
fields, and values encoded with trailing optional ones left out. Errors are :mod:`.nmea`'s."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from . import nmea
from .nmea import FieldCodec


def check_field_count(sentence_id: str, values: Sequence[str], low: int, high: int | None) -> None:
    """Raise :class:`FieldCountError` unless ``low <= len(values) <= high`` (``None``: no upper bound)."""
    if len(values) < low or (high is not None and len(values) > high):
        expected = f"{low}" if low == high else f"{low}..{high if high is not None else ''}"
        raise nmea.FieldCountError(f"{sentence_id} expects {expected} fields, found {len(values)}")


def decode_field(sentence_id: str, index: int, name: str, codec: FieldCodec[Any], text: str) -> Any:
    """Decode field ``index`` (0-based, reported 1-based), naming it in any error."""
    try:
        return codec.decode(text)
    except nmea.FieldValueError as err:
        raise nmea.FieldValueError(f"{sentence_id} field {index + 1} ({name}): {err.reason}") from None


def decode_named(
    sentence_id: str, values: Sequence[str], start: int, layout: Sequence[tuple[str, FieldCodec[Any]]]
) -> dict[str, Any]:
    """Decode consecutive fields from ``values[start]`` by a ``(name, codec)`` layout; an absent
    trailing optional field reads as ``None``."""
    out: dict[str, Any] = {}
    for offset, (name, codec) in enumerate(layout):
        i = start + offset
        out[name] = decode_field(sentence_id, i, name, codec, values[i]) if i < len(values) else None
    return out


def encode_values(sentence_id: str, values: Sequence[Any], codecs: Sequence[FieldCodec[Any]]) -> list[str]:
    """Encode ``values`` with their codecs; trailing ``None`` (optional) values are left out."""
    values = list(values)
    while values and values[-1] is None and codecs[len(values) - 1].optional:
        values.pop()
    out = []
    for i, (value, codec) in enumerate(zip(values, codecs), start=1):
        if value is None and not codec.optional:
            raise nmea.EncodeError(f"{sentence_id} field {i} is required")
        out.append(codec.encode(value))
    return out

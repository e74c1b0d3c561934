"""Typed command-line values: --set FIELD=VALUE typed from a dataclass's field
annotations, and a gate threshold."""

from __future__ import annotations

import argparse
import dataclasses
import typing
from typing import Any

TRUE, FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def parse_value(record: type, name: str, text: str) -> Any:
    """`text` as the type of `record`'s field `name`, or of a record field's field
    (`proposal_mix.planner`); ValueError naming the field."""
    hints = typing.get_type_hints(record)
    fields = [field.name for field in dataclasses.fields(record) if field.init]
    outer, dot, inner = name.partition(".")
    if outer not in fields:
        raise ValueError(f"unknown field {outer!r}; fields: {', '.join(fields)}")
    kind = hints[outer]
    if dataclasses.is_dataclass(kind):
        inner_fields = [field.name for field in dataclasses.fields(kind)]
        if not dot:
            raise ValueError(f"{name} is a {kind.__name__}: set its fields one by one, "
                             f"{', '.join(f'{name}.{field}=' for field in inner_fields)}")
        try:
            return parse_value(kind, inner, text)
        except ValueError as error:
            raise ValueError(f"{outer}.{error}") from None
    if dot:
        raise ValueError(f"{outer} is a {kind.__name__}: it has no field {inner!r}")
    try:
        if kind is bool:
            if text.lower() not in TRUE + FALSE:
                raise ValueError(f"expected one of {', '.join(TRUE + FALSE)}")
            return text.lower() in TRUE
        if kind is int:
            number = float(text)  # 1e6 and 1_000_000 both mean an integer here
            if not number.is_integer():
                raise ValueError("expected an integer")
            return int(number)
        if kind in (float, str):
            return kind(text)
    except ValueError as error:
        raise ValueError(f"{name}={text!r}: {name} is a {kind.__name__}: {error}") from None
    raise ValueError(f"{name}: a {kind} field cannot be set from the command line")


def parse_overrides(pairs: list[str], record: type | None = None) -> dict[str, Any]:
    """FIELD=VALUE pairs as typed values of `record`'s fields (default: TrainConfig);
    SystemExit naming the field on a bad pair."""
    if record is None:
        from seditor_ros.training.config import TrainConfig

        record = TrainConfig
    overrides = {}
    for pair in pairs:
        name, separator, text = pair.partition("=")
        if not separator:
            raise SystemExit(f"--set {pair!r}: expected FIELD=VALUE")
        try:
            overrides[name] = parse_value(record, name, text)
        except ValueError as error:
            raise SystemExit(f"--set {error}") from None
    return overrides


def gate_threshold(text: str) -> float:
    """argparse type of --gate-threshold(s): a probability in (0, 1)."""
    from seditor_ros.policy.networks import checked_gate_threshold

    try:
        return checked_gate_threshold(float(text))
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None

"""The neighbour-report fields of `Measurements`: what each neighbour reports of itself (its speed, turn rate and
per-edge speed budget; a proximity neighbour's radius and speed limit). They are gathered per graph edge
(`sender_`) or proximity pair (`near_`) only for the readers that declare them (Law.reports,
SafetyFilter.reports): most laws read none. A leaf module, so the law contract and the sensor share the list,
and what an undeclared field holds (`NotGathered`, which raises `UndeclaredReport` on use)."""

from __future__ import annotations

from typing import Any, NoReturn

__all__ = ["REPORTS", "NotGathered", "UndeclaredReport"]

REPORTS = ("sender_speed", "sender_turn_rate", "sender_budget", "near_radius", "near_max_speed")


class UndeclaredReport(RuntimeError):
    """A reader used a neighbour-report field of `Measurements` (REPORTS) that it did not declare, so the
    sensor did not gather it."""

    def __init__(self, field: str, reader: str) -> None:
        super().__init__(f"{reader} reads Measurements.{field}, which it does not declare, so it was not "
                         f"gathered: add {field!r} to its reports (reports = frozenset({{{field!r}}}), docs/laws.md)")
        self.field = field
        self.reader = reader


class NotGathered:
    """What a `Measurements` report field (REPORTS) holds when no reader declared it: every use of it as an
    array (indexing, arithmetic, numpy functions, its attributes, len, iteration, truth) raises
    UndeclaredReport naming the field; its repr, copies and pickles do not."""

    __slots__ = ("field", "reader")

    def __init__(self, field: str, reader: str = "the law") -> None:
        self.field = field
        self.reader = reader

    def fail(self, *args: Any, **kwargs: Any) -> NoReturn:  # noqa: ARG002 - stands in for every array method
        raise UndeclaredReport(self.field, self.reader)

    def __getattr__(self, name: str) -> NoReturn:
        if name.startswith("__") or name in NotGathered.__slots__:  # protocol probes (copy, pickle) are not uses
            raise AttributeError(name)
        self.fail()

    def __repr__(self) -> str:
        return f"<{self.field}: not gathered (undeclared)>"

    def __copy__(self) -> NotGathered:
        return self

    def __deepcopy__(self, memo: dict[int, Any]) -> NotGathered:
        return self

    def __reduce__(self) -> tuple[type[NotGathered], tuple[str, str]]:
        return NotGathered, (self.field, self.reader)

    __hash__ = object.__hash__


for _use in ("__array__", "__array_ufunc__", "__array_function__", "__getitem__", "__len__", "__iter__",
             "__contains__", "__bool__", "__float__", "__int__", "__index__", "__neg__", "__pos__", "__abs__",
             "__eq__", "__ne__", "__lt__", "__le__", "__gt__", "__ge__", "__matmul__", "__rmatmul__",
             *(f"__{side}{op}__" for op in ("add", "sub", "mul", "truediv", "floordiv", "mod", "pow", "and",
                                            "or", "xor") for side in ("", "r"))):
    setattr(NotGathered, _use, NotGathered.fail)
del _use

"""The one list of a kind of named record: decoders (``seg2reg.service.core.decoders``,
``seg2reg.model.decoders``) and output formats (``seg2reg.service.outputs``).

A ``Registry`` is a read-only mapping from each record's ``name`` to the record, in registration
order; ``lookup`` turns an unknown name into the kind's error, listing the names it knows.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Optional, Protocol, TypeVar

from seg2reg.service.core.errors import Seg2RegError


class Named(Protocol):
    """A record a registry holds: anything with a ``name``."""

    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=Named)


class Registry(Mapping[str, T]):
    """Named records of one kind.

    Args:
        kind: what the records are, for messages ("decoder").
        records: the records; their names must be distinct.
        error: what ``lookup`` raises for an unknown name.
    """

    def __init__(self, kind: str, records: Iterable[T], error: type[Seg2RegError]) -> None:
        self.kind, self.error = kind, error
        self._records: dict[str, T] = {}
        for record in records:
            if record.name in self._records:
                raise ValueError(f"two {kind}s are named {record.name!r}")
            self._records[record.name] = record

    def __getitem__(self, name: str) -> T:
        return self._records[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._records)

    def __len__(self) -> int:
        return len(self._records)

    def lookup(self, name: str, error: Optional[type[Seg2RegError]] = None) -> T:
        """The record ``name``.

        Raises:
            Seg2RegError: ``error`` (default: the registry's) for an unknown name.
        """
        try:
            return self._records[name]
        except KeyError:
            known = ", ".join(self._records)
            raise (error or self.error)(f"unknown {self.kind} {name!r}; known: {known}") from None

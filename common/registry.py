"""Named objects by name, in registration order: the one mechanism behind the task and scoring registries."""

from __future__ import annotations

from typing import Generic, TypeVar

T = TypeVar("T")


class Registry(Generic[T]):
    """Instances of ``kind`` registered under their ``name`` attribute.

    Args:
        kind: the class every registered object must be an instance of.
        noun: what the error messages call one of them ("a task").
        taken: the message for a name already registered, with ``{name!r}`` in it.
    """

    def __init__(self, kind: type[T], noun: str, taken: str) -> None:
        self.kind, self.noun, self.taken = kind, noun, taken
        self._items: dict[str, T] = {}

    def register(self, item: T, *, replace: bool = False) -> T:
        """Register ``item`` under ``item.name`` (``ValueError`` if the name is taken, unless ``replace``)."""
        name = getattr(item, "name", None)
        if not isinstance(item, self.kind) or not name:
            raise ValueError(f"{self.noun} must be a {self.kind.__name__} with a name, got {item!r}")
        if name in self._items and not replace and self._items[name] is not item:
            raise ValueError(self.taken.format(name=name))
        self._items[name] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove ``name`` (for tests that register their own)."""
        self._items.pop(name, None)

    def names(self) -> tuple[str, ...]:
        """The registered names, in registration order."""
        return tuple(self._items)

    def find(self, name: object) -> T | None:
        """The object called ``name``, or None (also for a ``name`` that is not a string)."""
        return self._items.get(name) if isinstance(name, str) else None

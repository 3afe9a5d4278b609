"""One exception hierarchy. Messages say what is wrong, where, and how to fix it."""

from __future__ import annotations


class EraRouteError(Exception):
    """Base class of every error era-route raises on purpose."""


class DesignError(EraRouteError, ValueError):
    """A design file or dict is invalid; `path` is the JSON path of the offending field."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)


class SearchError(EraRouteError, ValueError):
    """A search was called with bad arguments (the argument is named in the message)."""


class CheckError(EraRouteError, ValueError):
    """The checker cannot check a layout as asked (e.g. which cell); `option` names the option."""

    def __init__(self, option: str, message: str) -> None:
        self.option = option
        self.message = message
        super().__init__(f"{option}: {message}" if option else message)

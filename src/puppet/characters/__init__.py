"""Built-in characters: ``names()`` and ``load(name) -> Skeleton``.

Each is a ``puppet-character`` JSON file beside this module (regenerate them with
``tools/make_builtins.py``).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

from ..errors import PuppetError
from ..skeleton import Skeleton


class UnknownCharacterError(PuppetError, LookupError):
    pass


@lru_cache(maxsize=1)
def names() -> tuple[str, ...]:
    """Names of the built-in characters, sorted."""
    files = resources.files(__package__).iterdir()
    return tuple(sorted(f.name[:-5] for f in files if f.name.endswith(".json")))


@lru_cache(maxsize=None)
def _text(name: str) -> str:
    return resources.files(__package__).joinpath(f"{name}.json").read_text(encoding="utf-8")


def load(name: str) -> Skeleton:
    """A fresh Skeleton of built-in character ``name``."""
    import json

    if name not in names():
        raise UnknownCharacterError(f"unknown character {name!r}; built-in characters: {', '.join(names())}")
    return Skeleton.from_dict(json.loads(_text(name)), source=f"<character {name}>")

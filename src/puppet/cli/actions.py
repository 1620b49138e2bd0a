"""Command groups with actions (``puppet rig info RIG``, ``puppet scene check SCENE``…): one way to declare them."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def group(sub, name: str, help: str, description: str = ""):
    """The command group ``name`` (``puppet NAME ACTION …``): the sub-parsers its actions are added to."""
    p = sub.add_parser(name, help=help, description=description or None)
    return p.add_subparsers(dest=f"{name}_command", metavar="ACTION", required=True)


def action(actions, name: str, func: Callable[[argparse.Namespace], int], help: str, *operands: str,
           **parser_options) -> argparse.ArgumentParser:
    """The action ``name`` of a :func:`group`, run by ``func(args)``; ``operands``: its positional arguments, each
    named by its metavar (``"RIG"`` gives ``args.rig``). Returns its parser, for the options."""
    q = actions.add_parser(name, help=help, **parser_options)
    for metavar in operands:
        q.add_argument(metavar.lower(), metavar=metavar)
    q.set_defaults(func=func)
    return q

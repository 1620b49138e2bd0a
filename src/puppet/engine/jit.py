"""The one JIT policy of puppet: every numba kernel is compiled through :func:`kernel`.

Every kernel is ``numba.njit`` with

- ``cache=True``: the first run compiles (seconds) and writes the machine code
  beside the module in ``__pycache__``; later processes load it;
- ``nogil=True``: a device reader thread and the viewer's frame loop run kernels
  concurrently;
- ``error_model="numpy"``: a division by zero gives inf / nan as numpy does, with
  no per-division check (callers validate their inputs before the kernel);
- no fast-math, except ``contract=True``: fused multiply-add, which changes
  rounding at the 1e-16 level and is allowed only where a kernel says why.

``parallel=True`` runs ``numba.prange`` loops on numba's thread pool.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])

prange = numba.prange


def kernel(*, parallel: bool = False, contract: bool = False) -> Callable[[F], F]:
    """The decorator compiling a function under the policy above.

    Examples
    --------
    >>> @kernel()
    ... def add(a, b):
    ...     return a + b
    >>> add(1.0, 2.0)
    3.0
    """
    fastmath: bool | set[str] = {"contract"} if contract else False
    decorator = numba.njit(cache=True, nogil=True, error_model="numpy", fastmath=fastmath, parallel=parallel)
    # A compiled kernel is called like the function it compiles.
    return cast("Callable[[F], F]", decorator)

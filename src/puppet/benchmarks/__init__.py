"""``puppet bench``: timing sections, each a module here with ``run(quick=False) -> dict``.

A section returns ``{"title": str, "rows": [[label, value, note], ...], "json": {...}}``.
Times are medians over many repetitions (see :func:`median_time`), measured in one
process so ratios compare like with like. Nothing here is asserted in tests: these
machines are noisy, and speed is reported, not enforced.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..extras import missing_extra

#: Section modules in the order they run; a missing optional one is reported, not fatal.
SECTIONS = ("core", "stages", "ik", "devices", "serial_latency", "hand", "live", "render")


def median_time(fn: Callable[[], object], repeat: int = 25, number: int | None = None,
                budget: float = 0.5) -> float:
    """Median seconds per call of ``fn``, timing ``number`` calls per sample.

    ``number`` defaults to as many calls as fit in ~budget/repeat seconds, so timer
    overhead is negligible for microsecond calls.
    """
    fn()  # warm (JIT, caches)
    if number is None:
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-7)
        number = max(1, int(budget / repeat / one))
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return float(np.median(samples))


def median_times_in_turns(fns: Sequence[Callable[[], object]], rounds: int = 25,
                          budget: float = 1.5) -> list[float]:
    """Median seconds per call of each of ``fns``, their samples taken in turns.

    Round after round, each function is timed for about ``budget / rounds / len(fns)``
    seconds. A machine that switches between fast and slow states for seconds at a time
    then slows every function's samples alike, so a ratio of these medians compares the
    functions, not the moments each happened to be measured in.
    """
    numbers = []
    for fn in fns:
        fn()  # warm (JIT, caches)
        t0 = time.perf_counter()
        fn()
        one = max(time.perf_counter() - t0, 1e-7)
        numbers.append(max(1, int(budget / rounds / len(fns) / one)))
    samples: list[list[float]] = [[] for _ in fns]
    for _ in range(rounds):
        for fn, number, out in zip(fns, numbers, samples):
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            out.append((time.perf_counter() - t0) / number)
    return [float(np.median(s)) for s in samples]


def run_sections(names=None, quick: bool = False, progress=None, cold: bool = False) -> list[dict]:
    """Run the sections ``names`` (default: all); ``cold`` also times section core's one-time JIT compile."""
    out: list[dict] = []
    for name in names or SECTIONS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:
            missing = missing_extra(err, f"bench {name}")
            why = f"needs {missing.modules[0]}: {missing.install}" if missing else f"{err.name} not available"
            out.append({"name": name, "title": name, "rows": [["skipped", "", why]], "json": {}})
            continue
        if progress:
            progress(name)
        t0 = time.perf_counter()
        try:
            result = module.run(quick=quick, cold=True) if cold and name == "core" else module.run(quick=quick)
        except ModuleNotFoundError as err:
            missing = missing_extra(err, f"bench {name}")
            if missing is None:
                raise
            why = f"needs {missing.modules[0]}: {missing.install}"
            result = {"title": name, "rows": [["skipped", "", why]], "json": {}}
        except Exception as err:  # noqa: BLE001 - one broken section must not hide the others
            result = {"title": name, "rows": [["failed", "", f"{type(err).__name__}: {err}"]], "json": {}}
        result["name"] = name
        result["seconds"] = round(time.perf_counter() - t0, 2)
        out.append(result)
    return out


#: ``puppet bench`` tables fit a terminal this wide.
TABLE_WIDTH = 100
#: Labels longer than this get a line of their own (so one long label does not widen the table).
LABEL_MAX = 52
#: Values longer than this (the scaling grid) are aligned among themselves, not with the short ones.
VALUE_MAX = 24


def format_table(results: list[dict], width: int = TABLE_WIDTH) -> str:
    """The sections as aligned text at most ``width`` columns wide: label, value, note.

    Rows with short values share one alignment; rows with wide values (the scaling
    grid) get their own. A label too long for its column sits on a line of its
    own above the value, and notes wrap under themselves.
    """
    import textwrap

    lines = []
    for res in results:
        lines.append(f"\n== {res['title']}  ({res.get('seconds', 0):.1f} s)")
        rows = [([str(c) for c in row] + ["", "", ""])[:3] for row in res["rows"]]
        # One alignment for the rows with short values, one for the wide ones (the scaling grid).
        align = {}
        for wide in (False, True):
            group = [r for r in rows if (len(r[1]) > VALUE_MAX) == wide]
            fitting = [len(r[0]) for r in group if len(r[0]) <= LABEL_MAX]
            align[wide] = (max(fitting, default=0), max((len(r[1]) for r in group), default=0))
        for label, value, note in rows:
            w0, w1 = align[len(value) > VALUE_MAX]
            if len(label) > w0:
                lines.extend(textwrap.wrap(label, width, initial_indent="  ", subsequent_indent="    "))
                label = ""
            head = f"  {label:<{w0}}  {value:>{w1}}"
            if not note:
                lines.append(head.rstrip())
                continue
            room = width - len(head) - 2
            if room >= 24:
                wrapped = textwrap.wrap(note, room) or [""]
                lines.append(f"{head}  {wrapped[0]}")
                lines.extend(" " * (len(head) + 2) + w for w in wrapped[1:])
            else:
                lines.append(head.rstrip())
                lines.extend(textwrap.wrap(note, width, initial_indent="      ", subsequent_indent="      "))
    return "\n".join(lines).lstrip("\n")


def machine() -> dict:
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__}

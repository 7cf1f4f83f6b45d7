"""The order in which Gauss-Seidel steps the components, derived from the connection graph.

An edge A -> B (B reads an output of A) forces A to step before B only if B has direct feedthrough from that
input to one of its outputs (its modelDescription ``dependencies``; absent dependencies mean feedthrough on every
input, FMI 2.0). The order is a topological sort of those edges; components left free keep document order. A
cycle of feedthrough edges is an algebraic loop: it is broken at the component that comes first in the
document, with a warning (that component then sees the loop's values of the previous step).
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

from .errors import CosimError
from .fmi import FmuModel
from .system import ComponentModel, Link


def has_feedthrough(fmu: FmuModel, input_name: str) -> bool:
    """Does any output of ``fmu`` depend directly on ``input_name``?"""
    outputs = fmu.output_names()
    for out in outputs:
        deps = fmu.dependencies.get(out)
        if deps is None or input_name in deps:
            return True
    return False


def feedthrough_edges(components: Sequence[ComponentModel], links: Sequence[Link]) -> set[tuple[str, str]]:
    by_name = {c.name: c for c in components}
    edges = set()
    for lk in links:
        if not lk.parameter and lk.src != lk.dst and has_feedthrough(by_name[lk.dst].fmu, lk.dst_var):
            edges.add((lk.src, lk.dst))
    return edges


def gauss_seidel_order(
    components: Sequence[ComponentModel], links: Sequence[Link], given: Sequence[str] | None = None
) -> tuple[list[str], list[str]]:
    """``(order, warnings)``: component names in stepping order.

    ``given`` (e.g. ``--order a,b,c``) must name every component once and overrides the derived order.
    """
    names = [c.name for c in components]
    if given:
        return _check_given(given, names), []
    index = {n: i for i, n in enumerate(names)}
    edges = feedthrough_edges(components, links)
    indeg = {n: 0 for n in names}
    succ: dict[str, list[str]] = {n: [] for n in names}
    for a, b in sorted(edges):
        succ[a].append(b)
        indeg[b] += 1
    ready = [(index[n], n) for n in names if indeg[n] == 0]
    heapq.heapify(ready)
    order, warnings, done = [], [], set()
    while len(order) < len(names):
        if not ready:
            # algebraic loop: break it at the first remaining component in document order
            rest = [n for n in names if n not in done]
            loop = _cycle_members(rest, succ)
            first = min(loop, key=index.__getitem__)
            warnings.append(
                f"algebraic loop between {', '.join(sorted(loop, key=index.__getitem__))}: "
                f"'{first}' steps first and sees the previous step's values from the loop"
            )
            indeg[first] = 0
            heapq.heappush(ready, (index[first], first))
        _, n = heapq.heappop(ready)
        if n in done:
            continue
        done.add(n)
        order.append(n)
        for m in succ[n]:
            if m not in done:
                indeg[m] -= 1
                if indeg[m] == 0:
                    heapq.heappush(ready, (index[m], m))
    return order, warnings


def _check_given(given: Sequence[str], names: list[str]) -> list[str]:
    given = [g.strip() for g in given if g.strip()]
    unknown = [g for g in given if g not in names]
    missing = [n for n in names if n not in given]
    dup = sorted({g for g in given if given.count(g) > 1})
    parts = [
        f"{what} {', '.join(items)}"
        for what, items in (("unknown", unknown), ("missing", missing), ("repeated", dup))
        if items
    ]
    if parts:
        raise CosimError(
            f"--order must list every component exactly once ({'; '.join(parts)}); components: {', '.join(names)}"
        )
    return given


def _cycle_members(rest: list[str], succ: dict[str, list[str]]) -> set[str]:
    """Nodes of ``rest`` on a cycle among themselves (strongly connected, size > 1 or self-loop)."""
    rest_set = set(rest)
    reach = {}
    for n in rest:
        seen, stack = set(), [n]
        while stack:
            for m in succ[stack.pop()]:
                if m in rest_set and m not in seen:
                    seen.add(m)
                    stack.append(m)
        reach[n] = seen
    members = {n for n in rest if n in reach[n]}
    return members or set(rest)

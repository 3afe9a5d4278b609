"""Connected components of the free space, so that a connection with no way is known to
have none without a search that floods the grid to prove it (part of the router).

The labels (`floodk.label_free`) hold for the nodes no net's pins reserve, on the grid of
obstacles and routed wires (`Router.hard_blocked` / `hard_forb`). Routing a net only adds
wires, which block nodes and forbid moves: labels made before still join at least the
nodes the grid joins, so they stay sound (only weaker). Taking a net's wires out
(`Router._uncommit`) frees nodes and moves in the boxes it resets: `freed` joins the labels
there (`floodk.merge_box`, sets of labels in a union-find), in work proportional to the
boxes; a trial that puts the grid back exactly as it was (rip-up's attempts, `trial`)
puts the labels back too, so that failed trials do not weaken them. A search of net i may
use, besides the labelled nodes, its own pin reservations; `floodk.joined` joins the label
sets through those. Everything else a search adds (a window's fence, a corridor,
forbidden vias and nodes, pin halos, cut spacing) only blocks more.

Labelling costs a pass over the grid, so it is done once the searches that proved a
connection has no way (`unreachable`: what labels made then would have saved; not those
stopped by a work limit, nor those of rip-up's limited trials) have expanded LABEL_WORK
times the grid's nodes since the last labels (or since the start): at most about what
they cost, and never on a design whose searches all find their way. As wires are routed
and taken out the labels grow weaker (sets only ever join), and the failures they no
longer catch pay for new ones, made outside trials only.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING, Iterator

import numpy as np

from .floodk import joined, label_free, merge_box

if TYPE_CHECKING:
    from .router import Router

LABEL_WORK = 1.0  # grids' worth of nodes expanded by failed searches before labelling


class Components:
    """A router's free-space labels, made when failed searches have paid for them."""

    def __init__(self, router: "Router") -> None:
        self.router = router
        self.labels: np.ndarray | None = None
        self.alias = np.zeros(1, dtype=np.int32)  # label -> a label of its set (union-find)
        self.count = 0  # labels in use: 1..count
        self.failed_work = 0  # nodes expanded by searches that found no way, since the last labels
        self.labellings = 0
        self.proved = 0  # connections known to have no way from the labels
        self.nodes = int(np.prod(router.shape))
        self._depth = 0  # open `trial`s
        self._log: list[tuple] = []  # (r0, r1, c0, c1, labels there before) of `freed` within them

    def failed(self, expanded: int) -> None:
        """A search expanded this many nodes to find that its connection has no way."""
        self.failed_work += int(expanded)

    def before(self, boxes: list[tuple[int, int, int, int]]) -> list | None:
        """The grid (hard blocked, forbidden) in these boxes (rows [r0, r1) x cols [c0, c1),
        every layer) before a net's wires are taken out there, for `freed`; None when there
        are no labels to keep."""
        if self.labels is None:
            return None
        rt = self.router
        return [(rt.hard_blocked[:, r0:r1, c0:c1].copy(), rt.hard_forb[:, r0:r1, c0:c1].copy())
                for r0, r1, c0, c1 in boxes]

    def freed(self, boxes: list[tuple[int, int, int, int]], was: list | None) -> None:
        """The boxes hold the grid after a net's wires were taken out there (`was`: as
        `before` gave them): join the labels across what changed."""
        if self.labels is None or was is None:
            return
        rt = self.router
        L = rt.shape[0]
        need = self.count + 1 + sum(L * (r1 - r0) * (c1 - c0) for r0, r1, c0, c1 in boxes)
        if need > len(self.alias):  # room for a new label per freed node
            grown = np.arange(max(need, 2 * len(self.alias)), dtype=np.int32)
            grown[:len(self.alias)] = self.alias
            self.alias = grown
        for (r0, r1, c0, c1), (hard_was, forb_was) in zip(boxes, was):
            if self._depth:
                self._log.append((r0, r1, c0, c1, self.labels[:, r0:r1, c0:c1].copy()))
            self.count = merge_box(self.labels, self.alias, self.count, rt.hard_blocked, rt._owner, rt.hard_forb,
                                   rt.corner_cutting, r0, r1, c0, c1, hard_was, forb_was)

    @contextmanager
    def trial(self) -> Iterator["_Mark"]:
        """Within the `with`, `undo()` of the mark it yields puts the labels back as they
        were at its start: call it once the grid is back exactly as it was then."""
        self._depth += 1
        try:
            yield _Mark(self)
        finally:
            self._depth -= 1
            if not self._depth:
                self._log.clear()

    def apart(self, i: int, tree: np.ndarray, goal: np.ndarray) -> bool:
        """True when net i's search from the (k, 3) `tree` nodes to the `goal` node cannot
        succeed on the grid as it is now (with wires, net i's own pins released); False
        when it may, or when no labels are worth making yet."""
        rt = self.router
        if self.failed_work >= LABEL_WORK * self.nodes and not self._depth:  # (a trial's own
            # wires make most of its failures: labels made inside it would serve it alone)
            self.labels, self.count = label_free(rt.hard_blocked, rt._owner, rt.hard_forb, rt.corner_cutting)
            self.alias = np.arange(self.count + 1, dtype=np.int32)
            self.failed_work = 0
            self.labellings += 1
        if self.labels is None:
            return False
        mine = rt._halo_nodes[i]
        mine = mine[(rt._owner.reshape(-1)[mine] == i + 1) & ~rt.hard_blocked.reshape(-1)[mine]]
        starts = np.ravel_multi_index(tuple(tree.T), rt.shape).astype(np.int64)
        g = int(np.ravel_multi_index(tuple(goal), rt.shape))
        if joined(self.labels, self.alias, np.sort(mine).astype(np.int64), starts, g):
            return False
        self.proved += 1
        return True


class _Mark:
    """The labels as at the start of a `Components.trial`; `undo()` puts them back."""

    def __init__(self, comp: Components) -> None:
        self.comp = comp
        self.labels = comp.labels
        self.count = comp.count
        self.alias = comp.alias[:comp.count + 1].copy()
        self.at = len(comp._log)

    def undo(self) -> None:
        comp = self.comp
        assert comp.labels is self.labels  # no labels are made inside a trial (`apart`)
        if comp.labels is None:
            return
        for r0, r1, c0, c1, before in reversed(comp._log[self.at:]):
            comp.labels[:, r0:r1, c0:c1] = before
        del comp._log[self.at:]
        comp.alias[:self.count + 1] = self.alias
        comp.count = self.count

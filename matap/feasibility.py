"""Completability of MDP states: the exact test behind the dead-end-safe mode (claim E5).

Feasibility ignores times, so an MDP state is fully described, for this purpose, by the set R of
remaining tasks. For a task t whose predecessors (all skills) are done, skill s is *linked in*
at t when t has an s-predecessor or is the ``next`` of an s-agent: then t's s-agent is fixed (it
is bound to t). Otherwise t needs a *free* s-agent, and if t also has an s-successor, taking t
*opens* an s-chain: that agent stays bound until the chain ends. ``free_s`` is |A_s| minus the
number of open s-chains. All of this is static per task, see :class:`ChainStructure`.

Lemma (exchange). If state R has a completion and an available task t opens no chain, then R - t
has a completion. Proof: take a completion order sigma of R and move t to the front. Tasks before
t's old place keep their predecessors (none of them is t's successor: a successor comes after t
in sigma) and see at least as many free agents of every skill, because taking t frees an agent
(t ends an s-chain), keeps the count (t continues a chain, or uses a free agent and returns it),
and never binds one (t opens nothing). Tasks after t's old place see the same state as before.

Hence (1) taking non-opening tasks needs no look-ahead, (2) an exact depth-first search only
branches over opening tasks, and (3) with at most one linked skill no state ever dead-ends:
a bound task is always available (its other skills are never bound, so they have free agents),
and when no agent is bound every chain head with done predecessors is available.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .graph import group_index, kahn, link_components
from .instance import Instance


class SearchLimit(RuntimeError):
    """The exact completability search hit its node limit (the answer is unknown)."""


@dataclass(frozen=True, eq=False)
class ChainStructure:
    """Static chain facts of an instance (see the module docstring)."""

    inst: Instance

    @cached_property
    def linked_in(self) -> np.ndarray:
        """(S, T) bool: t's s-agent is fixed once t's predecessors are done."""
        inst = self.inst
        li = inst.pred >= 0
        li = li.copy()
        for a in np.flatnonzero(inst.next_task >= 0):
            li[inst.agent_skill[a], inst.next_task[a]] = True
        return li

    @cached_property
    def needs_free(self) -> np.ndarray:
        """(S, T) bool: t takes a free s-agent."""
        return self.inst.required.T & ~self.linked_in

    @cached_property
    def opens(self) -> np.ndarray:
        """(S, T) bool: taking t binds a free s-agent to t's s-successor."""
        return self.needs_free & (self.inst.succ >= 0)

    @cached_property
    def closes(self) -> np.ndarray:
        """(S, T) bool: taking t releases the s-agent bound to it."""
        return self.linked_in & (self.inst.succ < 0) & self.inst.required.T

    @cached_property
    def opening(self) -> np.ndarray:
        """(T,) bool: t opens at least one chain."""
        return self.opens.any(axis=0)

    @cached_property
    def capacity(self) -> np.ndarray:
        return np.bincount(self.inst.agent_skill, minlength=self.inst.n_skills)

    @cached_property
    def pred_lists(self) -> tuple[tuple[int, ...], ...]:
        p = self.inst.pred
        return tuple(tuple(int(u) for u in p[:, t] if u >= 0) for t in range(self.inst.n_tasks))

    @cached_property
    def succ_lists(self) -> tuple[tuple[int, ...], ...]:
        s = self.inst.succ
        return tuple(tuple(int(v) for v in s[:, t] if v >= 0) for t in range(self.inst.n_tasks))

    @cached_property
    def needs_free_lists(self) -> tuple[tuple[int, ...], ...]:
        nf = self.needs_free
        return tuple(tuple(np.flatnonzero(nf[:, t]).tolist()) for t in range(self.inst.n_tasks))

    @cached_property
    def delta_free(self) -> np.ndarray:
        """(T, S) int: change of free_s after taking t (+1 closes, -1 opens)."""
        return (self.closes.astype(np.int64) - self.opens.astype(np.int64)).T.copy()

    @cached_property
    def trivially_safe(self) -> bool:
        """At most one linked skill: the plain mask never dead-ends (module docstring, (3))."""
        return len(self.inst.linked_skills) <= 1

    def free_counts(self, remaining: np.ndarray) -> np.ndarray:
        """free_s for the state with remaining-task mask ``remaining``."""
        inst = self.inst
        R = remaining
        # bound s-agents: remaining tasks that are linked in on s with the predecessor done
        pred_done = np.ones_like(self.linked_in)
        has_pred = inst.pred >= 0
        pred_done[has_pred] = ~R[inst.pred[has_pred]]
        bound = self.linked_in & pred_done & R[None, :]
        return self.capacity - bound.sum(axis=1)

    @cached_property
    def components(self) -> tuple[np.ndarray, ...]:
        """Tasks connected by precedence links on any skill (tickets, in the data center)."""
        return tuple(link_components(self.inst))

    def completion(self, remaining: np.ndarray, *, node_limit: int = 20_000) -> list[int] | None:
        """A completion order of the state with remaining-task mask ``remaining``, or None.

        First tries to finish one component at a time (the components holding bound agents
        first), each by exact search inside the component; if that fails, searches the whole
        state. None means no completion exists; a search that would exceed ``node_limit`` nodes
        raises :class:`SearchLimit` instead of guessing.
        """
        order = self._by_components(remaining, node_limit)
        if order is not None:
            return order
        return self._search(remaining, self.free_counts(remaining), node_limit)

    def _by_components(self, remaining: np.ndarray, node_limit: int) -> list[int] | None:
        R = remaining.copy()
        bound = self.linked_in & R[None, :]
        comps = [c[R[c]] for c in self.components]
        comps = [c for c in comps if len(c)]
        if len(comps) <= 1:
            return None
        pred_done = np.ones_like(self.linked_in)
        has_pred = self.inst.pred >= 0
        pred_done[has_pred] = ~R[self.inst.pred[has_pred]]
        held = (bound & pred_done).sum(axis=0)  # bound agents waiting at each task
        comps.sort(key=lambda c: (-int(held[c].sum()), int(c[0])))
        order: list[int] = []
        for c in comps:
            sub = np.zeros_like(R)
            sub[c] = True
            try:
                o = self._search(sub, self.free_counts(R), node_limit)
            except SearchLimit:
                return None
            if o is None:
                return None
            order += o
            R[c] = False
        return order

    def _search(self, remaining: np.ndarray, free0: np.ndarray, node_limit: int) -> list[int] | None:
        """Exact depth-first search over the tasks of ``remaining`` from free counts ``free0``."""
        R = set(np.flatnonzero(remaining).tolist())
        free = [int(x) for x in free0]
        preds, succs = self.pred_lists, self.succ_lists
        nfree, opening = self.needs_free_lists, self.opening
        dfree = self.delta_free.tolist()
        npend = {t: sum(1 for u in preds[t] if u in R) for t in R}
        readyset = {t for t in R if npend[t] == 0}
        failed: set[frozenset] = set()
        nodes = [0]

        def avail(t: int) -> bool:
            return all(free[s] > 0 for s in nfree[t])

        def take(t: int) -> None:
            R.discard(t)
            readyset.discard(t)
            for s, d in enumerate(dfree[t]):
                free[s] += d
            for v in succs[t]:
                npend[v] -= 1
                if npend[v] == 0:
                    readyset.add(v)

        def untake(t: int) -> None:
            for v in succs[t]:
                if npend[v] == 0:
                    readyset.discard(v)
                npend[v] += 1
            for s, d in enumerate(dfree[t]):
                free[s] -= d
            R.add(t)
            readyset.add(t)

        def search(order: list[int]) -> bool:
            taken = 0
            while True:
                nodes[0] += 1
                if nodes[0] > node_limit:
                    raise SearchLimit(f"completability search exceeded {node_limit} nodes")
                t = next((t for t in readyset if not opening[t] and avail(t)), None)
                if t is None:
                    break
                take(t)
                order.append(t)
                taken += 1
            if not R:
                return True
            key = frozenset(R)
            if key not in failed:
                cands = sorted(
                    (t for t in readyset if avail(t)), key=lambda t: (-sum(dfree[t]), t)
                )
                for t in cands:
                    take(t)
                    order.append(t)
                    if search(order):
                        return True
                    order.pop()
                    untake(t)
                failed.add(key)
            for _ in range(taken):
                untake(order.pop())
            return False

        order: list[int] = []
        return order if search(order) else None

    @cached_property
    def component_of(self) -> np.ndarray:
        return group_index(self.components, self.inst.n_tasks)

    def check_order(self, remaining: np.ndarray, order: list[int], free0=None) -> bool:
        """Whether taking the tasks of ``order`` (all of ``remaining``) one by one is feasible."""
        R = remaining
        free = (self.free_counts(R) if free0 is None else free0).tolist()
        pred_lists, nfree, dfree = self.pred_lists, self.needs_free_lists, self.delta_free_lists
        done = ~R
        done = done.copy()
        for t in order:
            for u in pred_lists[t]:
                if not done[u]:
                    return False
            for s in nfree[t]:
                if free[s] <= 0:
                    return False
            for s, d in dfree[t]:
                free[s] += d
            done[t] = True
        return True

    @cached_property
    def delta_free_lists(self) -> tuple[tuple[tuple[int, int], ...], ...]:
        df = self.delta_free
        return tuple(tuple((int(s), int(df[t, s])) for s in np.flatnonzero(df[t]))
                     for t in range(self.inst.n_tasks))

    def quick_witness(self, remaining: np.ndarray, t: int, witness: list[int] | None):
        """Try cheap completions of the state ``remaining`` (t already taken) built from a
        witness of the state before t: t's component first, or the witness as it is."""
        if not witness:
            return None
        rest = [u for u in witness if u != t]
        comp = self.component_of
        mine = [u for u in rest if comp[u] == comp[t]]
        others = [u for u in rest if comp[u] != comp[t]]
        for cand in (mine + others, rest):
            if self.check_order(remaining, cand):
                return cand
        return None

    def topological(self, remaining: np.ndarray) -> list[int]:
        """The remaining tasks in an order that respects every precedence link."""
        R = set(np.flatnonzero(remaining).tolist())
        preds, succs = self.pred_lists, self.succ_lists
        npend = {t: sum(1 for u in preds[t] if u in R) for t in R}
        return kahn(npend, succs, sorted((t for t in R if npend[t] == 0), reverse=True))

    def slack(self, remaining: np.ndarray) -> bool:
        """Sufficient test: no order of the remaining tasks can run out of free agents.

        For each skill, the bound agents plus the chains still to open (plus one when a task
        that needs a free agent without opening a chain remains) fit in the skill's capacity.
        """
        R = remaining
        free = self.free_counts(R)
        to_open = (self.opens & R[None, :]).sum(axis=1)
        single = ((self.needs_free & ~self.opens) & R[None, :]).any(axis=1)
        return bool(np.all(to_open + single <= free))

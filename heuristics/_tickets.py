"""Tickets of an instance: grouping, aggregation and the precedence order inside a ticket.

A *ticket* is a group of tasks that the dispatching rules schedule as one job (paper section
5.2, "we group tasks per tickets and aggregate their parameters").

* Grouping: tasks that carry a ``ticket`` label are grouped by that label; a task without a label
  belongs to the group of its precedence component (the tasks connected to it by precedence links
  on any skill, taking only unlabelled tasks into account). So on a data-center instance the
  tickets are the labelled tickets, and on a plain MATAP file every precedence chain (or tree of
  chains sharing tasks) is a ticket and every free task is a ticket of its own.
* Ticket order of the instance: groups are numbered by the index of their first task in the
  file (the "come" order of FCFS).
* Order inside a ticket: a topological order of the precedence links among the ticket's tasks
  (all skills), ties broken by the task's index in the file.
* Aggregation: the processing time of a ticket is the sum of its tasks' durations plus, for every
  precedence link u -> v on skill s inside the ticket, the mean over the agents of skill s of the
  transfer time delta_{a,u,v} (the time the linked agent needs between the two tasks, which no
  choice of agents avoids). Without transfer times this is the plain sum of durations.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from matap.graph import group_index, link_roots, topological_order
from matap.instance import Instance


@dataclass(frozen=True, eq=False)
class Tickets:
    """The ticket structure of ``inst`` (computed once per instance, see the module docstring).

    Attributes
    ----------
    groups
        One int array per ticket, in ticket order of the instance; each array lists the ticket's
        tasks in precedence (topological) order.
    names
        One name per ticket: its label, or the id of its first task when unlabelled.
    """

    inst: Instance
    groups: tuple[np.ndarray, ...]
    names: tuple[str, ...]

    @cached_property
    def processing(self) -> np.ndarray:
        """(K,) float: aggregated processing time of each ticket (module docstring)."""
        inst = self.inst
        dur = inst.duration
        link = link_transfer(inst).sum(axis=0)
        out = np.empty(len(self.groups))
        for k, g in enumerate(self.groups):
            out[k] = float(dur[g].sum()) + float(link[g].sum())
        return out

    @cached_property
    def ticket_of(self) -> np.ndarray:
        """(T,) int: the ticket index of every task."""
        return group_index(self.groups, self.inst.n_tasks)

    def order(self, rule: str) -> np.ndarray:
        """Ticket indices in the order of ``rule`` (``fcfs``, ``spt`` or ``lpt``).

        FCFS: the ticket order of the instance; SPT: increasing aggregated processing time; LPT:
        decreasing. Ties keep the instance order (stable sort).
        """
        K = len(self.groups)
        if rule == "fcfs":
            return np.arange(K, dtype=np.int64)
        p = self.processing
        if rule == "spt":
            return np.argsort(p, kind="stable").astype(np.int64)
        if rule == "lpt":
            return np.argsort(-p, kind="stable").astype(np.int64)
        raise ValueError(f"rule must be fcfs, spt or lpt, got {rule!r}")

    def task_order(self, ticket_order: np.ndarray) -> np.ndarray:
        """(T,) int: the tasks, ticket after ticket in ``ticket_order``, each in precedence
        order."""
        if not len(ticket_order):
            return np.zeros(0, dtype=np.int64)
        return np.concatenate([self.groups[k] for k in ticket_order]).astype(np.int64)


def link_transfer(inst: Instance) -> np.ndarray:
    """(S, T) float: entry (s, v) is the mean over the agents of skill s of delta_{a,u,v} when v
    has the s-predecessor u, else 0 (the transfer a precedence link always costs)."""
    out = np.zeros((inst.n_skills, inst.n_tasks))
    for s in range(inst.n_skills):
        v = np.flatnonzero(inst.pred[s] >= 0)
        if not len(v):
            continue
        u = inst.pred[s, v]
        ag = inst.agents_of_skill[s]
        mats = inst.transfer[inst.transfer_index[ag]]  # (|A_s|, T, T)
        out[s, v] = mats[:, u, v].mean(axis=0)
    return out


def tickets(inst: Instance) -> Tickets:
    """The :class:`Tickets` of ``inst``, cached on the instance."""
    return inst.memo("_heuristics_tickets", lambda: _build(inst))


def _build(inst: Instance) -> Tickets:
    T = inst.n_tasks
    labels = inst.tickets
    # components of the precedence links between unlabelled tasks
    root = link_roots(inst, np.asarray([lab is None for lab in labels], dtype=bool)).tolist()
    key_index: dict[tuple[str, object], int] = {}
    members: list[list[int]] = []
    names: list[str] = []
    for t in range(T):
        lab = labels[t]
        key: tuple[str, object] = ("label", lab) if lab is not None else ("comp", root[t])
        k = key_index.get(key)
        if k is None:
            k = key_index[key] = len(members)
            members.append([])
            names.append(lab if lab is not None else inst.task_ids[t])
        members[k].append(t)
    groups = tuple(_topological(inst, m) for m in members)
    return Tickets(inst, groups, tuple(names))


def _topological(inst: Instance, tasks: list[int]) -> np.ndarray:
    """``tasks`` in a topological order of the precedence links among them (ties: index)."""
    out = topological_order(inst.succ, inst.pred, tasks)
    if len(out) != len(tasks):  # impossible for a valid instance (chains are acyclic)
        raise ValueError("precedence links inside a ticket form a cycle")
    return np.asarray(out, dtype=np.int64)

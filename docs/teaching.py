# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # MATAP in one sitting: the formulation on a tiny instance
#
# This notebook walks through the Multi-Agent Task Assignment Problem of the paper (section 3)
# with `matap`: a tiny instance built in Python, its data in the paper's notation, the schedule
# of equation (1) computed by hand and by the evaluator, the MIP's constraints (a)-(e) exported
# and solved by an outside solver, the construction MDP step by step with its masks, the dead end
# that refutes claim E5 and the safe mode that avoids it, exact methods against the dispatching
# rules and the learned policy, and Gantt charts.
#
# It is kept as `docs/teaching.py` (jupytext "percent" format: every `# %%` starts a cell) and
# as `docs/teaching.ipynb`. Run it as a notebook (`jupyter lab docs/teaching.ipynb`) or as a
# script (`python docs/teaching.py`, a few seconds); the test suite runs the script
# (`tests/test_teaching.py`). The file formats are described in [formats.md](formats.md), the
# model in [formulation.md](formulation.md).

# %%
# ruff: noqa: E402 (a notebook: each import where it is first used)
import tempfile
from pathlib import Path

import numpy as np

from matap import methods
from matap.instance import Instance
from matap.plan import Plan, evaluate

np.set_printoptions(precision=2, suppress=True)
WORK = Path(tempfile.mkdtemp(prefix="matap-teaching-"))

# %% [markdown]
# ## 1. A tiny instance, built in Python
#
# Two skills (delivery robot DR, human worker HW), three agents, three tasks of two tickets:
# ticket k0 is a *load* L (a DR job at the warehouse) followed by a *process* P at a rack (DR and
# HW together); ticket k1 is a process Q. The DR that loads at L must drive straight on to P (a
# precedence link on skill DR), and DR1 is already committed to Q (its `next` task).

# %%
doc = {
    "format": "matap-instance/1", "name": "tiny", "time_unit": "min",
    "skills": ["DR", "HW"],
    "agents": [
        {"id": "DR0", "skill": "DR", "ready": 0.0, "next": None},
        {"id": "DR1", "skill": "DR", "ready": 2.0, "next": "Q"},
        {"id": "HW0", "skill": "HW", "ready": 1.0, "next": None},
    ],
    "tasks": [
        {"id": "L", "duration": 4.0, "skills": ["DR"], "ticket": "k0", "kind": "load"},
        {"id": "P", "duration": 10.0, "skills": ["DR", "HW"], "ticket": "k0", "kind": "process"},
        {"id": "Q", "duration": 5.0, "skills": ["DR", "HW"], "ticket": "k1", "kind": "process"},
    ],
    "transfer": {"DR": [[0, 3, 6], [3, 0, 2], [6, 2, 0]],
                 "HW": [[0, 1, 1], [1, 0, 7], [1, 7, 0]]},
    "initial_transfer": {"DR0": [1, 5, 5], "DR1": [2, 4, 3], "HW0": [9, 2, 6]},
    "precedence": [{"skill": "DR", "before": "L", "after": "P"}],
}
inst = Instance.from_dict(doc)  # checks every rule of docs/formats.md
path = WORK / "tiny.json"
inst.save(path)
print(inst.n_tasks, "tasks,", inst.n_agents, "agents, skills", inst.skills)

# %% [markdown]
# ## 2. The data in the paper's notation
#
# `Instance` holds read-only arrays indexed by task, agent and skill in file order:
# δ_v (`duration`), λ_sv (`required`), δ_i(a) (`ready`), λ_av (`next_task`), δ_auv (`transfer`,
# one matrix per skill unless an agent has its own) and δ_av (`initial_transfer`); λ_suv is in
# `succ`/`pred`.

# %%
print("tasks          ", inst.task_ids)
print("duration δ_v   ", inst.duration)
print("λ_sv (rows: tasks, columns: DR, HW)\n", inst.required.astype(int))
print("ready δ_i(a)   ", dict(zip(inst.agent_ids, inst.ready, strict=True)))
print("next λ_av      ", {a: inst.task_ids[t] for a, t in
                          zip(inst.agent_ids, inst.next_task, strict=True) if t >= 0})
print("DR transfer δ_DR,u,v\n", inst.agent_transfer(inst.agent_index["DR0"]))
print("initial transfer δ_av\n", inst.initial_transfer)
print("precedence λ_DR,L,P: successor of L on DR =",
      inst.task_ids[inst.succ[inst.skills.index("DR"), inst.task_index["L"]]])

# %% [markdown]
# ## 3. Equation (1) by hand, then by the evaluator
#
# A plan x gives each agent a sequence of tasks. A task starts when the last of its agents
# arrives: y_v = max over its agents a of (z_u + δ_auv), with u the task a did before v, or
# δ_i(a) + δ_av when v is a's first task; z_v = y_v + δ_v. Here is one plan, and the times
# computed with a plain loop that repeats the rule until nothing changes:

# %%
sequences = {"DR0": ["L", "P"], "DR1": ["Q"], "HW0": ["Q", "P"]}


def schedule_by_hand(inst, sequences):
    """Equation (1) by fixed-point iteration (fine for a plan without circular waits)."""
    T = inst.task_index
    y = {v: 0.0 for v in inst.task_ids}
    for _ in range(inst.n_tasks + 1):
        z = {v: y[v] + inst.duration[T[v]] for v in y}
        new = dict.fromkeys(y, 0.0)
        for a, seq in sequences.items():
            ai = inst.agent_index[a]
            for k, v in enumerate(seq):
                if k == 0:
                    arrive = inst.ready[ai] + inst.initial_transfer[ai, T[v]]
                else:
                    u = seq[k - 1]
                    arrive = z[u] + inst.agent_transfer(ai)[T[u], T[v]]
                new[v] = max(new[v], arrive)
        y = new
    return y, {v: y[v] + inst.duration[T[v]] for v in y}


y, z = schedule_by_hand(inst, sequences)
cmax = max(max(z.values()), inst.ready.max())   # the initial tasks end at the ready times
csum = sum(z.values()) + inst.ready.sum()        # ... and count in C_sum
print("by hand:   y =", y, " z =", z, f" C_max = {cmax}, C_sum = {csum}")

plan = Plan.from_dict({"format": "matap-plan/1", "sequences": sequences}, inst)
sch = evaluate(inst, plan)  # the single judge of every plan in matap
print("evaluator: y =", dict(zip(inst.task_ids, sch.start, strict=True)), " z =",
      dict(zip(inst.task_ids, sch.end, strict=True)), f" C_max = {sch.cmax}, C_sum = {sch.csum}")
assert (sch.cmax, sch.csum) == (cmax, csum)

# %% [markdown]
# The evaluator also says why a plan is infeasible, e.g. when DR1 does not start with its
# committed task Q (constraint (e)) or when L and P get different robots (constraint (d)):

# %%
for bad in ({"DR0": ["L"], "DR1": ["Q", "P"], "HW0": ["Q", "P"]},
            {"DR0": ["L", "P", "Q"], "HW0": ["Q", "P"]}):
    print(evaluate(inst, Plan.from_dict({"format": "matap-plan/1", "sequences": bad}, inst)).reason)

# %% [markdown]
# ## 4. The MIP: constraints (a)-(e), exported and solved outside matap
#
# `matap export --paper-form` writes only the paper's model: (a) z = y + δ, the linearised (b),
# (c) one agent per required skill, (d) precedence arcs, (e) initial links, the path rows
# `p_` (x is a path per agent) and `o_` ranks where zero-length arcs would allow a circular wait.
# The objective's constant (for C_sum the sum of the ready times, the fixed variable
# `ready_sum`) is in the file, so any solver reports matap's value.

# %%
from matap.cli import main

lp = WORK / "tiny-paper.lp"
main(["export", str(path), "--objective", "csum", "--paper-form", "--out", str(lp)])
print(lp.read_text())

# %%
import highspy

h = highspy.Highs()
h.setOptionValue("output_flag", False)
h.readModel(str(lp))
h.run()
print("HiGHS on the exported file: C_sum =", h.getInfo().objective_function_value)
exact = methods.solve("enum", inst, "csum")  # exhaustive search, the project's oracle
print("exhaustive search:          C_sum =", exact.value, exact.status)

# %% [markdown]
# ## 5. The construction MDP, step by step
#
# The paper builds a plan one action at a time: an action is a task and one agent per required
# skill. The state offers two masks (True = allowed): which tasks may be taken now
# (`valid_tasks`: remaining, predecessors done, enough free agents, conditions 1-4 of eq. (6)) and,
# for a task, which agents may serve it (`agent_mask`: an agent bound to a task by a link serves
# only that task). The reward is minus the completion time (C_sum) or minus the increase of the
# makespan (C_max).

# %%
from matap.mdp import State


def show(state):
    ids, aids = inst.task_ids, inst.agent_ids
    valid = state.valid_tasks()
    print("  valid tasks:", [ids[t] for t in np.flatnonzero(valid)])
    for t in np.flatnonzero(valid):
        print(f"    agents for {ids[t]}:", [aids[a] for a in np.flatnonzero(state.agent_mask(t))])


st = State(inst)
show(st)
for task, agents in (("Q", ("DR1", "HW0")), ("L", ("DR0",)), ("P", ("DR0", "HW0"))):
    t, ags = inst.task_index[task], [inst.agent_index[a] for a in agents]
    r = st.reward(t, ags, "csum")
    z_t = st.step(t, ags)
    print(f"step ({task}, {'+'.join(agents)}): z = {z_t}, reward C_sum {r}")
    if not st.done:
        show(st)
print("C_sum from the rewards:", st.objective_value("csum"), "= evaluator:",
      evaluate(inst, st.plan()).csum)

# %% [markdown]
# ## 6. The dead end (claim E5 refuted) and the safe mode
#
# The paper claims that conditions 1-4 never lead into a state without a valid action. With
# links on two skills they can: in `matap/examples/e5-counterexample.json` (see
# [e5-dead-ends.md](e5-dead-ends.md)) taking C first binds the only Y agent to A, while A still
# waits for B, which needs a Y agent.

# %%
import matap

e5 = Instance.load(Path(matap.__file__).parent / "examples" / "e5-counterexample.json")
plain = State(e5, safe=False)
print("plain: valid", [e5.task_ids[t] for t in np.flatnonzero(plain.valid_tasks())])
c = e5.task_index["C"]
plain.step(c, plain.earliest_agents(c))
print("after C: valid", [e5.task_ids[t] for t in np.flatnonzero(plain.valid_tasks())],
      "with", plain.n_remaining, "tasks left: a dead end")

safe = State(e5, safe=True)  # looks ahead: offers only tasks after which a completion exists
print("safe:  valid", [e5.task_ids[t] for t in np.flatnonzero(safe.valid_tasks())])
print("exhaustive search:", methods.solve("enum", e5, "csum").plan.to_dict(e5)["sequences"])

# %% [markdown]
# ## 7. Exact against rules against the learned policy
#
# A small generated data-center instance (4 tickets; `matap generate --tickets 4 --agents
# DR=2,HW=2,WR=1,WS=1 --seed 1`): CP-SAT proves the optimum, the paper's dispatching rules
# (FCFS, SPT, LPT) and `greedy` build a plan in milliseconds, `ls` improves one, and the learned
# policy (shipped checkpoints; needs the `learned` extra) decodes one.

# %%
from matap import datacenter

dc = datacenter.generate(4, agents={"DR": 2, "HW": 2, "WR": 1, "WS": 1}, seed=1)
names = ["cpsat", "fcfs", "spt", "lpt", "greedy", "ls", "policy"]
results = {}
for m in names:
    try:
        limit = 0.5 if m == "ls" else 10  # ls improves until its time is up
        results[m] = methods.solve(m, dc, "cmax", time_limit=limit, seed=0)
    except Exception as e:  # noqa: BLE001 - e.g. the policy without torch installed
        print(f"{m}: not available ({type(e).__name__}: {e})")
best = results["cpsat"].value
print(f"{'method':8s} {'C_max':>8s} {'gap':>7s} status")
for m, r in results.items():
    gap = round(100 * (r.value - best) / best, 6) + 0.0  # + 0.0: no "-0.0"
    print(f"{m:8s} {r.value:8.2f} {gap:6.1f}% {r.status}")

# %% [markdown]
# ## 8. Gantt charts
#
# One row per agent, grouped by skill. Grey hatched: travel or set-up (the transfer time);
# white: waiting for the task's other agents; dark hatched: the agent's initial task; bars in
# the ticket's colour, labelled with the task id where it fits.

# %%
from matap.plotting import gantt_figure

fig = gantt_figure(dc, [results["cpsat"].plan, results["fcfs"].plan],
                   titles=["cpsat (optimal)", "fcfs (rule)"])
png = WORK / "gantt.png"
fig.savefig(png, dpi=90)
print("Gantt chart:", png)

import builtins

if getattr(builtins, "__IPYTHON__", False):  # in a notebook: show the picture
    from IPython.display import Image, display

    display(Image(filename=str(png)))

# %% [markdown]
# ## 9. The same from the command line
#
# ```
# matap solve tiny.json --method enum --objective csum --out plan.json
# matap evaluate tiny.json plan.json --json
# matap export tiny.json --objective csum --paper-form --out tiny.lp
# matap solve day.json --method ls --objective cmax --timetable day.csv --start 08:00
# matap gantt tiny.json plan.json --out gantt.png
# ```

"""Per-row, batch-independent random numbers for the batched construction.

A plan built by the policy must be a function of (instance, seed, checkpoint) alone, never of
which other instances share its batch or how the batch is padded. Drawing the random node ids
(and the samples of ``policy-sample``) from one generator over a padded (B, N) tensor breaks
that: the numbers a row gets depend on B, on its position and on the padding. Here every random
number is a pure function of

* the row's key: a 32-bit hash of (seed, the instance's content fingerprint, the row's sample
  index), :func:`row_keys`;
* the construction step, a stream number (node ids, task sampling, agent sampling) and the
  index of the entity in its *instance* (task u, agent a, or skill s times ``SKILL_STRIDE``
  plus agent a), never a padded position.

The hash is a counter-based 32-bit mixer (xor-shift-multiply with the constant 0x45d9f3b)
applied in int64 arithmetic with every product below 2**63, so it is exact on every device.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np
import torch

from matap.instance import Instance

MASK32 = 0xFFFFFFFF
_MULT = 0x45D9F3B  # < 2**27: x * _MULT < 2**59 for x < 2**32 (no int64 overflow)
SKILL_STRIDE = 1 << 16  # agent index a of skill s -> s * SKILL_STRIDE + a
STREAM_IDS, STREAM_TASK, STREAM_AGENT = 1, 2, 3


def fingerprint(inst: Instance) -> str:
    """A content hash of the instance (every array that defines it, and its ids)."""
    h = hashlib.sha256()
    for arr in (inst.agent_skill, inst.ready, inst.next_task, inst.duration, inst.required,
                inst.transfer, inst.transfer_index, inst.initial_transfer, inst.succ, inst.pred):
        a = np.ascontiguousarray(arr)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    h.update("\x00".join(inst.task_ids).encode() + b"\x01" + "\x00".join(inst.agent_ids).encode())
    return h.hexdigest()


def row_keys(instances: Sequence[Instance], seed: int, repeat: int = 1, offset: int = 0,
             device: str | torch.device = "cpu") -> torch.Tensor:
    """(len(instances) * repeat,) int64 keys in [0, 2**32): row i*repeat+j gets the key of
    (seed, fingerprint of instance i, sample index offset + j)."""
    keys = []
    for inst in instances:
        fp = fingerprint(inst)
        for j in range(repeat):
            d = hashlib.sha256(f"{int(seed)}:{fp}:{offset + j}".encode()).digest()
            keys.append(int.from_bytes(d[:4], "little"))
    return torch.tensor(keys, dtype=torch.int64, device=device)


def mix32(x: torch.Tensor) -> torch.Tensor:
    """A bijective 32-bit mixer on int64 tensors holding values in [0, 2**32)."""
    x = ((x >> 16) ^ x) & MASK32
    x = (x * _MULT) & MASK32
    x = ((x >> 16) ^ x) & MASK32
    x = (x * _MULT) & MASK32
    return ((x >> 16) ^ x) & MASK32


def uniform(keys: torch.Tensor, step: int, stream: int, index: torch.Tensor) -> torch.Tensor:
    """Uniform numbers in (0, 1), float32, of shape ``keys.shape + index.shape[1:]`` when
    ``index`` is (B, ...) (per-row entity indices) or ``keys.shape + index.shape`` when it is
    1-D and shared by every row. Pure function of (key, step, stream, index)."""
    k = mix32(keys ^ (int(step) & MASK32))
    k = mix32(k ^ int(stream))
    if index.dim() == 1:
        idx = index[None, :]
        k = k[:, None]
    else:
        idx = index
        k = k.view(-1, *([1] * (index.dim() - 1)))
    h = mix32(k ^ (idx.to(torch.int64) & MASK32))
    return ((h >> 9).to(torch.float32) + 0.5) / float(1 << 23)  # 24 bits: exact in float32


def gumbel(keys: torch.Tensor, step: int, stream: int, index: torch.Tensor) -> torch.Tensor:
    """Standard Gumbel noise from :func:`uniform` (arg max of logits + noise = a sample)."""
    return -torch.log(-torch.log(uniform(keys, step, stream, index)))

"""``torch.compile`` as codriver uses it: the env's pure step functions and, with ``algo.compile_update``,
the losses' forward passes (their backward then runs AOTAutograd's compiled graph).

TorchRL's own scripts compile the update function (``torchrl._utils.compile_with_warmup(update, mode=...)``,
``CudaGraphModule`` on a GPU); codriver compiles the loss forward only, since the trainers' backward,
gradient clip and fused Adam step sit outside Dynamo's graph either way (``Tensor.backward`` and the
fused optimiser are graph breaks). Dynamo's default ``recompile_limit`` (8) stands; each call's cache is
its own (``isolate_recompiles``), so the critic and actor losses, which TorchRL wraps in one shared
wrapper function, do not evict each other.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import TypeVar

import torch

F = TypeVar("F", bound=Callable)

TRACING_WARNING_MODULES = r"(torch|tensordict)(\.|$)"
"""Where the warnings come from that tracing a loss raises and eager runs do not (tensordict's
``to_module`` reads a flag torch 2.13 deprecated, Dynamo instantiates TorchRL's ``safeatanh`` autograd
function and reads ``.grad`` of non-leaf tensors as it builds its variables): ignored around compiled
losses; TorchRL's and codriver's own warnings pass."""


UNGUARDED = ("_TENSORCLASS_MEMO", "SUPPORTED_NODES")
"""Globals Dynamo would guard on and codriver's compiled functions drop: the size of tensordict's
``is_tensorclass`` cache (any new class checked anywhere in the process grows it, and each growth
recompiled the env step, ~10 s) and the version of pytree's registry of node types (TorchRL's eager
``deactivate_vmap`` loop pops the TensorDict types from it and puts them back at every call, which
recompiled the compiled losses of any trainer in the same process)."""


def guard_filter(entries) -> list[bool]:
    """Keep every Dynamo guard but those on :data:`UNGUARDED`."""
    return [not any(name in entry.name for name in UNGUARDED) for entry in entries]


def compile_function(
    fn: F, options: dict | None = None, *, dynamic: bool | None, fullgraph: bool = True, isolate: bool = False
) -> F:
    """``torch.compile(fn)`` with :func:`guard_filter`; ``isolate``: a recompile cache of its own, not
    shared with other compiled callables of the same code object."""
    options = {**(options or {}), "guard_filter_fn": guard_filter}
    return torch.compile(fn, fullgraph=fullgraph, dynamic=dynamic, options=options, isolate_recompiles=isolate)


def compile_loss(fn: F, *, fullgraph: bool) -> F:
    """A loss forward (a loss module, or a method such as ``TD3Loss.value_loss``) compiled for fixed
    minibatch shapes (``dynamic=False``); ``fullgraph`` where the loss traces without a graph break."""
    compiled = compile_function(fn, dynamic=False, fullgraph=fullgraph, isolate=True)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", module=TRACING_WARNING_MODULES)
            return compiled(*args, **kwargs)

    return call


__all__ = ["compile_function", "compile_loss", "guard_filter"]

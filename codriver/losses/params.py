"""Parameter groups of TorchRL loss modules: the trainable leaves of a functional parameter set.

Exports: ``trainable_parameters``.
"""

from __future__ import annotations

from torch import nn

__all__ = ["trainable_parameters"]


def trainable_parameters(params) -> list[nn.Parameter]:
    """The ``nn.Parameter`` leaves of a ``TensorDictParams`` (buffers left out), in sorted-key order."""
    leaves = (params.get(key) for key in sorted(params.keys(True, True), key=str))
    return [leaf for leaf in leaves if isinstance(leaf, nn.Parameter)]

"""Exploration noise for Stable-Baselines3's TD3 annealed as codriver's (``codriver-bench td3``)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.noise import NormalActionNoise


class LinearlyAnnealedNormalNoise(NormalActionNoise):
    """SB3's ``NormalActionNoise`` whose sigma falls by ``decrement`` per call down to ``sigma_end``.

    SB3 gives each of the B slots its own copy (``VectorizedActionNoise``), called once per vector
    step; a decrement of B (sigma_init - sigma_end) / annealing_frames per call anneals sigma per
    frame, as codriver's ``LinearlyAnnealedGaussian`` does.
    """

    def __init__(self, mean: np.ndarray, sigma_init: float, sigma_end: float, decrement: float):
        if decrement < 0 or sigma_end > sigma_init:
            raise ValueError(
                f"sigma anneals down: got sigma_init={sigma_init}, sigma_end={sigma_end}, decrement={decrement}"
            )
        super().__init__(mean=mean, sigma=np.full_like(mean, sigma_init))
        self.sigma_end, self.decrement = sigma_end, decrement

    def __call__(self) -> np.ndarray:
        noise = super().__call__()
        self._sigma = np.maximum(self.sigma_end, self._sigma - self.decrement)
        return noise

"""The driver's intention as Gaussian potentials (the gesture-guidance paper, section II-A and eq. 8's
U_Neg, U_Traj and the pull toward y*_ref): a pointed position is uncertain (head-pose error, a moving
car, the driver accepting the area around it), so each hint is a Gaussian of configured width.

All functions take points [B, N, 2] and hint positions in one frame (the controller uses Frenet (s, d))
and return [B, N]; a hint that is off (``on`` False) contributes 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class PotentialConfig:
    """Widths (standard deviations, m) of the hint Gaussians."""

    obstacle_sigma_m: float = 1.5
    trajectory_sigma_m: float = 1.5
    destination_sigma_m: float = 15.0


def _dist2(points: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return ((points - target[:, None, :]) ** 2).sum(-1)


def obstacle_potential(points, obstacle, on, cfg: PotentialConfig = PotentialConfig()) -> torch.Tensor:
    """U_Neg [B, N] = exp(-|p - o|^2 / (2 sigma^2)): 1 on the pointed obstacle ``obstacle`` [B, 2], falling off."""
    return on[:, None] * torch.exp(-_dist2(points, obstacle) / (2.0 * cfg.obstacle_sigma_m**2))


def trajectory_potential(points, trajectory, on, cfg: PotentialConfig = PotentialConfig()) -> torch.Tensor:
    """U_Traj [B, N] = 1 - exp(-D^2 / (2 sigma^2)), D the distance to the nearest sample of the sketched
    ``trajectory`` [B, S, 2]: 0 on it, 1 far from it."""
    d2 = ((points[:, :, None, :] - trajectory[:, None, :, :]) ** 2).sum(-1).amin(-1)
    return on[:, None] * (1.0 - torch.exp(-d2 / (2.0 * cfg.trajectory_sigma_m**2)))


def destination_potential(points, destination, on, cfg: PotentialConfig = PotentialConfig()) -> torch.Tensor:
    """The pull toward the pointed ``destination`` [B, 2]: 1 - exp(-|p - g|^2 / (2 sigma^2)), 0 at the goal."""
    return on[:, None] * (1.0 - torch.exp(-_dist2(points, destination) / (2.0 * cfg.destination_sigma_m**2)))

"""``HintState``: the driver's standing hints per env slot in the controller's Frenet frame, and their expiry.

A hint lives until it is done: an obstacle once the car is ``passed_m`` past it, a destination once the
car is within ``reached_m`` of it or past it, a sketch once the car passes its end; a lane change or a
speed command holds until the next one.
"""

from __future__ import annotations

import torch
from tensordict import tensorclass


@tensorclass
class HintState:
    """Per slot [B]: the pointed obstacle, destination and sketch (Frenet s, d in m) with their on flags,
    the lane the controller holds and the goal speed."""

    obstacle_sd: torch.Tensor  # [B, 2] m
    obstacle_on: torch.Tensor  # [B] float 0/1
    destination_sd: torch.Tensor  # [B, 2] m
    destination_on: torch.Tensor  # [B] float 0/1
    trajectory_sd: torch.Tensor  # [B, S, 2] m, the B-spline samples of the sketch
    trajectory_on: torch.Tensor  # [B] float 0/1
    lane: torch.Tensor  # [B] int64, the lane held (lateral reference y*_ref)
    speed_goal_mps: torch.Tensor  # [B] m/s, v_goal of eq. 8

    @classmethod
    def empty(cls, n: int, n_trajectory: int, speed_goal_mps: float, device=None) -> HintState:
        zeros = torch.zeros(n, device=device)
        return cls(
            obstacle_sd=torch.zeros(n, 2, device=device),
            obstacle_on=zeros.clone(),
            destination_sd=torch.zeros(n, 2, device=device),
            destination_on=zeros.clone(),
            trajectory_sd=torch.zeros(n, n_trajectory, 2, device=device),
            trajectory_on=zeros.clone(),
            lane=torch.zeros(n, dtype=torch.int64, device=device),
            speed_goal_mps=zeros + speed_goal_mps,
            batch_size=[n],
        )


def expire(hints: HintState, s_m: torch.Tensor, d_m: torch.Tensor, passed_m: float = 8.0, reached_m: float = 4.0):
    """``hints`` with the obstacle, destination and sketch switched off where the car at (s_m, d_m) [B]
    is done with them (module docstring)."""
    obstacle_done = s_m > hints.obstacle_sd[:, 0] + passed_m
    to_goal = torch.hypot(hints.destination_sd[:, 0] - s_m, hints.destination_sd[:, 1] - d_m)
    goal_done = (to_goal < reached_m) | (s_m > hints.destination_sd[:, 0] + reached_m)
    sketch_done = s_m > hints.trajectory_sd[:, -1, 0]
    hints.obstacle_on = torch.where(obstacle_done, 0.0, hints.obstacle_on)
    hints.destination_on = torch.where(goal_done, 0.0, hints.destination_on)
    hints.trajectory_on = torch.where(sketch_done, 0.0, hints.trajectory_on)
    return hints


def where(mask: torch.Tensor, new: HintState, old: HintState) -> HintState:
    """``new``'s hints in the slots of ``mask`` [B], ``old``'s elsewhere."""
    fields = {}
    for name in HINT_FIELDS:
        a, b = getattr(new, name), getattr(old, name)
        fields[name] = torch.where(mask.view(-1, *([1] * (a.dim() - 1))), a, b)
    return HintState(**fields, batch_size=old.batch_size)


HINT_FIELDS = (
    "obstacle_sd",
    "obstacle_on",
    "destination_sd",
    "destination_on",
    "trajectory_sd",
    "trajectory_on",
    "lane",
    "speed_goal_mps",
)

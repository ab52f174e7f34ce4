"""Traffic prediction over the controller's horizon: constant velocity, or the gesture-guidance paper's
maneuver classifier (section III-A): a GRU over eq. 3's features picks one of the 45 quintic maneuvers
(eq. 4, ``quintic``), which is then the vehicle's forecast.

Eq. 3's features of a vehicle at each past step t - t' (t' in [0, t_h]), in Frenet coordinates:
[sum_m 1 / rho_s, sum_m 1 / rho_d, ds, dd] where rho_s, rho_d are its distances along and across the road
to each of its M surrounding vehicles (the ego car included; each distance at least ``min_distance_m``,
others farther than ``sensing_range_m`` along the road left out) and (ds, dd) its position at t - t'
relative to the ego car's position at t.

Training data are generated codriver traffic rollouts (the lane-change scenario driven by ``LaneExpert``),
each vehicle labelled by the maneuver it then drove (``quintic.maneuver_label``); ``python -m
codriver.guidance.prediction`` trains on training roads and reports accuracy on held-out roads against the
constant-velocity baseline and the majority class.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import torch
from torch import nn

from codriver.envs.traffic.lanes import lane_center_d_m, lane_of_d
from codriver.guidance.quintic import (
    DEFAULT_GRID,
    N_LONGITUDINAL,
    N_MANEUVERS,
    ManeuverGrid,
    maneuver_label,
    maneuver_trajectories,
)


def constant_velocity_prediction(traffic, t_s: torch.Tensor):
    """(s, d, heading) [B, K, H] of every vehicle at times ``t_s`` [H] ahead, keeping its speed and heading."""
    v = traffic.speed_mps[..., None]
    h = traffic.heading_rad[..., None]
    t = t_s[None, None, :]
    return traffic.s_m[..., None] + v * t, traffic.d_m[..., None] + v * torch.tan(h) * t, h.expand(-1, -1, t_s.shape[0])


@dataclass(frozen=True)
class FeatureConfig:
    """History and the distance floor of eq. 3's features."""

    history_steps: int = 8
    """t_h + 1 samples of the history ..."""
    stride: int = 5
    """... this many env steps apart (0.25 s at 20 Hz: 2 s of history)."""
    min_distance_m: float = 1.0
    sensing_range_m: float = 60.0
    position_scale_m: float = 50.0


def maneuver_features(ego_s, ego_d, hist_s, hist_d, hist_active, cfg: FeatureConfig = FeatureConfig()):
    """Eq. 3's inputs [B, K, T, 4] (module docstring) from the ego car's position now ``ego_s, ego_d`` [B]
    and the traffic's history ``hist_*`` [B, T, K] (oldest first) including the ego car's own track as
    column K (``hist_active`` says who exists)."""
    k = hist_s.shape[-1] - 1
    rho_s = (hist_s[..., :k, None] - hist_s[..., None, :]).abs()  # [B, T, K, K + 1]
    rho_d = (hist_d[..., :k, None] - hist_d[..., None, :]).abs()
    others = hist_active[..., None, :] & (rho_s < cfg.sensing_range_m)
    others = others & ~torch.eye(k, k + 1, dtype=torch.bool, device=hist_s.device)
    inv_s = (others / rho_s.clamp(min=cfg.min_distance_m)).sum(-1)
    inv_d = (others / rho_d.clamp(min=cfg.min_distance_m)).sum(-1)
    ds = (hist_s[..., :k] - ego_s[:, None, None]) / cfg.position_scale_m
    dd = hist_d[..., :k] - ego_d[:, None, None]
    feats = torch.stack([inv_s, inv_d, ds, dd], -1) * hist_active[..., :k, None]
    return feats.permute(0, 2, 1, 3)


class ManeuverGRU(nn.Module):
    """GRU over eq. 3's feature sequence [N, T, 4] -> logits [N, 45] of eq. 4's maneuver classes."""

    @classmethod
    def load(cls, path: str, hidden: int = 64) -> ManeuverGRU:
        """A model from a state_dict file that ``python -m codriver.guidance.prediction --save`` wrote."""
        model = cls(hidden)
        model.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        return model

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.gru = nn.GRU(4, hidden, batch_first=True)
        self.head = nn.Linear(hidden, N_MANEUVERS)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        _, last = self.gru(features)
        return self.head(last[-1])


def record_traffic(scenario: str, n_envs: int, steps: int, seed: int, heldout: bool, **overrides) -> dict:
    """[T, B, K + 1] tracks (column K the ego car) of ``steps`` env steps of ``scenario`` driven by
    ``LaneExpert``: s, d, speed, active, and the road's lane count and width."""
    from codriver.envs import make_env
    from codriver.envs.lane_expert import LaneExpert

    env = make_env(scenario, batch_size=n_envs, seed=seed, heldout=heldout, **overrides)
    expert = LaneExpert(env)
    td = env.reset()
    rows = []
    for _ in range(steps):
        drive, traffic = env.drive_state, env.task_state.traffic
        ego_speed = drive.vehicle.vx_mps[:, None]
        rows.append(
            (
                torch.cat([traffic.s_m, drive.s_m[:, None]], 1),
                torch.cat([traffic.d_m, drive.d_m[:, None]], 1),
                torch.cat([traffic.speed_mps, ego_speed], 1),
                torch.cat([traffic.is_car, torch.ones_like(ego_speed, dtype=torch.bool)], 1),
                drive.steps.clone(),
            )
        )
        td = env.step(td.set("action", expert(td)))["next"]
    s, d, v, active, ep_steps = (torch.stack(x) for x in zip(*rows))
    cfg = env.scenario.cfg
    return {
        "s": s,
        "d": d,
        "speed": v,
        "active": active,
        "steps": ep_steps,
        "n_lanes": cfg.n_lanes,
        "lane_width_m": cfg.lane_width_m,
        "dt_s": cfg.dt_s,
    }


def build_samples(tracks: dict, cfg: FeatureConfig = FeatureConfig(), grid: ManeuverGrid = DEFAULT_GRID):
    """(features [N, T, 4], labels [N], constant-velocity labels [N]) of every traffic car in every window
    of the tracks: ``history_steps`` samples ``stride`` steps apart up to t, then the maneuver it drove
    over the next ``grid.horizon_s`` (windows in one episode only, the car present throughout)."""
    s, d, v, active, steps = tracks["s"], tracks["d"], tracks["speed"], tracks["active"], tracks["steps"]
    n_lanes, width = tracks["n_lanes"], tracks["lane_width_m"]
    future = int(round(grid.horizon_s / tracks["dt_s"]))
    span = (cfg.history_steps - 1) * cfg.stride
    feats, labels, cv_labels = [], [], []
    n_steps = s.shape[0]
    k = s.shape[2] - 1
    for t in range(span, n_steps - future, cfg.stride):
        idx = torch.arange(t - span, t + 1, cfg.stride)
        same_episode = steps[t + future] - steps[t - span] == span + future  # [B]
        present = active[idx].all(0) & active[t + future] & same_episode[:, None]  # [B, K + 1]
        x = maneuver_features(
            s[t, :, k], d[t, :, k], s[idx].transpose(0, 1), d[idx].transpose(0, 1), active[idx].transpose(0, 1), cfg
        )  # [B, K, T, 4]
        lane_now, lane_then = lane_of_d(d[t], n_lanes, width), lane_of_d(d[t + future], n_lanes, width)
        label = maneuver_label(v[t + future] - v[t], lane_then - lane_now, grid)
        d_rate = (d[t] - d[t - cfg.stride]) / (cfg.stride * tracks["dt_s"])
        cv_lane = lane_of_d(d[t] + d_rate * grid.horizon_s, n_lanes, width)
        cv = maneuver_label(torch.zeros_like(v[t]), cv_lane - lane_now, grid)
        keep = present[:, :k]
        feats.append(x[keep])
        labels.append(label[:, :k][keep])
        cv_labels.append(cv[:, :k][keep])
    return torch.cat(feats), torch.cat(labels), torch.cat(cv_labels)


def train_classifier(
    features,
    labels,
    epochs: int = 20,
    batch: int = 256,
    lr: float = 3e-3,
    hidden: int = 64,
    seed: int = 0,
    balance: float = 0.0,
) -> ManeuverGRU:
    """A ``ManeuverGRU`` fitted by Adam on cross-entropy over ``epochs`` shuffled passes; each class
    weighs (its frequency)^-``balance`` (0: plain cross-entropy, 0.5: rare lane changes count more)."""
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    model = ManeuverGRU(hidden)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    freq = torch.bincount(labels, minlength=N_MANEUVERS).float().clamp(min=1.0) / len(labels)
    weight = freq**-balance
    weight = weight / (weight[labels].mean())
    for _ in range(epochs):
        order = torch.randperm(len(labels), generator=gen)
        for start in range(0, len(labels), batch):
            i = order[start : start + batch]
            loss = nn.functional.cross_entropy(model(features[i]), labels[i], weight=weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
    return model


def accuracy(predicted: torch.Tensor, labels: torch.Tensor) -> dict:
    """Exact-class accuracy, lateral-class accuracy, its balanced form (mean recall of the three lateral
    classes present: lane changes are rare, so keeping the lane scores high alone) and longitudinal
    accuracy within one speed bin."""
    lat_p, lat_y = predicted // N_LONGITUDINAL, labels // N_LONGITUDINAL
    recalls = [(lat_p[lat_y == c] == c).float().mean() for c in range(3) if (lat_y == c).any()]
    lon = (predicted % N_LONGITUDINAL - labels % N_LONGITUDINAL).abs() <= 1
    return {
        "exact": (predicted == labels).float().mean().item(),
        "lateral": (lat_p == lat_y).float().mean().item(),
        "lateral_balanced": torch.stack(recalls).mean().item(),
        "longitudinal_pm1": lon.float().mean().item(),
    }


class ManeuverPredictor:
    """The MPC's traffic forecast by the classifier: per vehicle the most likely of the 45 maneuvers'
    quintics, from a history it keeps of the traffic it is shown (one call per env step, as the controller
    makes). Until the history is full, and for vehicles that are not cars, constant velocity."""

    def __init__(
        self, model: ManeuverGRU, env, cfg: FeatureConfig = FeatureConfig(), grid: ManeuverGrid = DEFAULT_GRID
    ) -> None:
        base = getattr(env, "base_env", env)
        self.model, self.env, self.cfg, self.grid = model.eval(), base, cfg, grid
        self.history: list = []

    @torch.no_grad()
    def __call__(self, traffic, t_s):
        drive, sc = self.env.drive_state, self.env.scenario
        cfg = self.cfg
        row = (
            torch.cat([traffic.s_m, drive.s_m[:, None]], 1),
            torch.cat([traffic.d_m, drive.d_m[:, None]], 1),
            torch.cat([traffic.is_car, torch.ones_like(drive.s_m[:, None], dtype=torch.bool)], 1),
        )
        self.history = (self.history + [row])[-((cfg.history_steps - 1) * cfg.stride + 1) :]
        cv = constant_velocity_prediction(traffic, t_s)
        if len(self.history) < (cfg.history_steps - 1) * cfg.stride + 1:
            return cv
        rows = self.history[:: cfg.stride]
        hs, hd, ha = (torch.stack(x, 1) for x in zip(*rows))
        b, k = traffic.s_m.shape
        feats = maneuver_features(drive.s_m, drive.d_m, hs, hd, ha, cfg)
        cls = self.model(feats.reshape(b * k, *feats.shape[2:])).argmax(-1).view(b, k)
        width = sc.cfg.lane_width_m
        lane = lane_of_d(traffic.d_m, sc.cfg.n_lanes, width)
        centre = lane_center_d_m(lane.float(), sc.cfg.n_lanes, width)
        zero = torch.zeros_like(traffic.s_m)
        s_state = torch.stack([traffic.s_m, traffic.speed_mps, zero], -1)
        d_state = torch.stack([traffic.d_m, traffic.speed_mps * torch.tan(traffic.heading_rad), zero], -1)
        s_all, d_all = maneuver_trajectories(s_state, d_state, centre, width, t_s, self.grid)  # [B, K, 45, H]
        pick = cls[..., None, None].expand(b, k, 1, t_s.shape[0])
        s, d = s_all.gather(2, pick).squeeze(2), d_all.gather(2, pick).squeeze(2)
        heading = torch.atan2(torch.gradient(d, dim=-1)[0], torch.gradient(s, dim=-1)[0].clamp(min=1e-3))
        car = traffic.is_car[..., None]
        return torch.where(car, s, cv[0]), torch.where(car, d, cv[1]), torch.where(car, heading, cv[2])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Train the maneuver GRU on codriver traffic; held-out accuracy.")
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--epochs", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--balance", type=float, default=None, help="class weight exponent (0 = plain)")
    parser.add_argument("--save", default=None, help="write the trained GRU's state_dict here (for the study)")
    args = parser.parse_args(argv)
    train = build_samples(record_traffic("lane_change", args.envs, args.steps, args.seed, heldout=False))
    test = build_samples(record_traffic("lane_change", args.envs, args.steps, args.seed + 1, heldout=True))
    balance = {} if args.balance is None else {"balance": args.balance}
    model = train_classifier(train[0], train[1], epochs=args.epochs, seed=args.seed, **balance)
    with torch.no_grad():
        gru = model(test[0]).argmax(-1)
    majority = torch.bincount(train[1], minlength=N_MANEUVERS).argmax().expand_as(test[1])
    print(f"samples: train {len(train[1])}, held-out {len(test[1])}")
    for name, pred in (("gru", gru), ("constant_velocity", test[2]), ("majority_class", majority)):
        print(name, {k: round(v, 3) for k, v in accuracy(pred, test[1]).items()})
    if args.save:
        torch.save(model.state_dict(), args.save)


if __name__ == "__main__":
    main()

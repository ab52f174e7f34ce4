"""Scenario configs: plain dataclasses of primitives (also the Hydra schemas of ``conf/env``).

Every field is an override of ``make_env(scenario, preset=..., **overrides)`` (applied over the
named preset, ``codriver.envs.presets``); an unknown name raises. The field defaults here are the
bare base (``preset=None``); the "train" preset is what every entry point builds by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Dict, List, Optional

from codriver.envs.actions import ACTION_LAYOUTS
from codriver.envs.autopilot import RACE_EXPERTS
from codriver.envs.lanes import LANE_WIDTH_RANGE_M, MAX_LANES, ROAD_SHAPES
from codriver.envs.traffic.config import TrafficConfig


@dataclass
class ScenarioConfig:
    """Fields shared by every scenario."""

    vehicle: str = "race_car"
    """Vehicle preset: "race_car" or "road_car" (codriver.envs.vehicle)."""
    vehicle_params: Dict[str, float] = field(default_factory=dict)
    """Overrides of preset fields, e.g. {"mass_kg": 1200.0}."""
    action_layout: str = "throttle_brake"
    """"throttle_brake" (steer, throttle_brake) or "accelerate_brake" (steer, accelerate, brake)."""
    dt_s: float = 0.05
    """Control period, s (20 Hz; race paper Table A.3)."""
    substeps: int = 5
    """Physics substeps per control step."""
    lidar_rays: int = 17
    """Lidar rays against the road edges (race paper Table A.4: 17); 0 turns the lidar off."""
    lidar_fov_deg: float = 180.0
    lidar_range_m: float = 100.0
    lidar_scale_m: float = 300.0
    """Lidar ranges are divided by this in the observation (race paper Table A.4: 300)."""
    lidar_back_m: float = 8.0
    """The lidar tests edge segments from this far behind the car's road index ..."""
    lidar_ahead_m: float = 0.0
    """... to this far ahead (0: lidar_range_m). Hits beyond the window are not seen."""
    frenet_window: int = 16
    """Vertices around the last road index searched by the Frenet projection (about +-15 m)."""
    road_bank_size: int = 64
    """Procedural roads in the bank (each reset draws one)."""
    road_bank_seed: int = 0
    road_length_m: List[float] = field(default_factory=lambda: [1500.0, 4000.0])
    """Length range [min, max] of the procedural roads."""
    heldout: bool = False
    """Draw roads from the held-out bank (a separate seed) instead of the training bank."""
    max_time_s: float = 300.0
    """Episode time limit, s (truncated)."""
    start_speed_mps: float = 0.0
    reward_weights: Dict[str, float] = field(default_factory=dict)
    """Weights of the named reward terms; names not given keep their defaults."""
    compile: bool = False
    """torch.compile the pure step and reset functions."""


@dataclass
class RaceConfig(ScenarioConfig):
    """Race scenario (race paper): a closed track, laps, progress reward."""

    track: Optional[str] = "grand_prix"
    """Built-in track name or path of a track CSV; None drives the procedural circuit bank."""
    expert: str = "autopilot"
    """The scripted expert of demonstrations, DAgger labels and simulated humans (``RACE_EXPERTS``):
    "autopilot" (centre line, corner speeds at 8 m/s^2) or "racing_line" (the racing line at 90 % of
    the limit lap's speeds; it builds the line of every circuit first, about 0.3 s each)."""
    road_length_m: List[float] = field(default_factory=lambda: [2000.0, 6000.0])
    circuit_min_radius_m: float = 8.0
    """Tightest corner of a procedural circuit, m. The real circuits (TUM FTM racetrack database) have
    hairpins of 7-21 m radius, straights of 440-1250 m and laps of 3.9-7 km; with these defaults the
    64 training circuits have medians of 10.7 m, 420 m (10 % over 810 m) and 4.2 km."""
    circuit_handle_fraction: List[float] = field(default_factory=lambda: [0.05, 0.45])
    """Bezier handle length as a fraction of the chord, [min, max] (``roads.bezier_circuit``)."""
    circuit_width_m: List[float] = field(default_factory=lambda: [10.0, 15.0])
    """Total track width of a procedural circuit, [min, max] m, drawn per circuit (the real circuits'
    half-widths span 3.5-9.4 m)."""
    circuit_hairpin_probability: float = 0.0
    """Chance that a corner anchor becomes a hairpin finger (``roads.add_hairpins``). The real
    circuits have 0.62 corners per lap turning over 120 degrees at under 20 m radius; the default
    bank 0.02, and 0.50 with 0.1."""
    circuit_anchors: List[int] = field(default_factory=lambda: [10, 18])
    """Corners (Bezier anchors) per procedural circuit, [min, max]: with these, 3.2 corners under
    20 m radius per circuit on average, as on the real circuits (3.1)."""
    laps: int = 1
    """Lap goal: the episode finishes (truncated, finish reward) after this many laps."""
    sectors: int = 3
    random_start: bool = False
    """Start at a uniformly random point of the lap instead of the start line."""
    start_speed_min_mps: Optional[float] = None
    """None: every start at ``start_speed_mps``; else a uniformly random speed in
    [start_speed_min_mps, start_speed_mps], drawn per episode."""
    off_track_limit: float = 1.2
    backwards_speed_mps: float = 0.5
    low_progress_steps: int = 500
    stall_speed_mps: float = 1.0
    """Terminated ("stalled", weight -10) when progressing slower than this ...; 0 turns it off."""
    stall_grace_steps: int = 100
    """... after this many steps of the episode (5 s: a standing start gets going)."""
    action_penalty_scale: float = 15.0
    """p_sc of eq. (9) (Table A.2)."""
    action_penalty_bound: float = 1.2
    """p_bnd of eq. (9) (Table A.2)."""


@dataclass
class TorConfig(ScenarioConfig):
    """Take-over scenario (take-over thesis): an open road, the autopilot, then a take-over request."""

    vehicle: str = "road_car"
    action_layout: str = "accelerate_brake"
    lidar_rays: int = 0
    road_length_m: List[float] = field(default_factory=lambda: [300.0, 1000.0])
    probe_distances_m: List[float] = field(default_factory=lambda: [5.0, 10.0, 20.0, 35.0])
    probe_angles_deg: List[float] = field(default_factory=lambda: [-60.0, -30.0, 0.0, 30.0, 60.0])
    """Road probes (the thesis' 20 ray casts): every distance x every angle."""
    start_speed_mps: float = 13.0
    max_time_s: float = 120.0
    tor_min_fraction: float = 0.2
    tor_max_fraction: float = 0.6
    """The take-over request fires at a uniformly random fraction of the road length in this range."""
    reaction_threshold: float = 0.1
    """A control input counts as the reaction once |input| exceeds this."""
    off_road_limit: float = 1.0
    """Off the road (terminated) when |track position| exceeds this."""
    end_margin_m: float = 2.0
    """The segment end is reached this far before its last vertex."""
    autopilot_speed_min_mps: float = 12.0
    autopilot_speed_max_mps: float = 14.0
    autopilot_lookahead_m: float = 10.0


@dataclass
class MultiLaneConfig(ScenarioConfig):
    """Fields shared by the traffic scenarios (overtake, lane_change): multi-lane roads
    (``lanes.lane_road``), the traffic, the ego car's body, the lidar and the observed vehicles."""

    vehicle: str = "road_car"
    n_lanes: int = 2
    """Lanes of every road (2-4), numbered from the right (lane 0)."""
    lane_width_m: float = 3.5
    """Width of every lane, 3.5-3.75 m."""
    road_shapes: List[str] = field(default_factory=lambda: ["straight", "curve", "s_bend"])
    """Shapes the roads are drawn from, uniformly (``lanes.ROAD_SHAPES``)."""
    road_radius_m: List[float] = field(default_factory=lambda: [250.0, 600.0])
    """[min, max] radius of a road's bends."""
    road_length_m: List[float] = field(default_factory=lambda: [500.0, 700.0])
    road_bank_size: int = 32
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    """The traffic's counts, sizes and driver parameter ranges; ``traffic.max_vehicles`` is K."""
    ego_length_m: float = 4.5
    ego_width_m: float = 1.9
    """The ego car's box for collisions and the road edge."""
    lidar_rays: int = 24
    lidar_fov_deg: float = 360.0
    lidar_range_m: float = 60.0
    lidar_scale_m: float = 60.0
    lidar_back_m: float = 60.0
    nearest_vehicles: int = 5
    """Rows of the K-nearest-vehicles part of the observation (highway-env's Kinematics: 5)."""
    gap_range_m: float = 200.0
    """Gaps and times to collision are reported up to this (m; s at 1 m/s closing speed)."""
    observe_lane_speeds: bool = False
    """Add the observation's ``lane_speeds`` part: the speeds of the nearest vehicles ahead and behind
    in the lanes right of, at and left of the ego car, relative to its own."""
    road_preview_m: List[float] = field(default_factory=list)
    """Distances ahead along the road (m) at which the observation's ``road_preview`` part gives the
    road centre line's lateral position in the ego frame, as a camera sees the lanes bend; empty: no
    such part."""
    occupancy_grid: List[int] = field(default_factory=list)
    """[rows, cols] of a bird's-eye occupancy grid of the vehicles in the ego frame, the observation's
    last part (``occupancy``, row-major, row 0 farthest ahead, column 0 farthest left), for CNN policies
    (``network.grid``); empty: no grid. The lane-change paper's policy drove from a 160 x 80 camera."""
    occupancy_cell_m: float = 1.0
    """Side of a grid cell (m)."""
    occupancy_ahead_m: Optional[float] = None
    """The grid reaches this far ahead of the ego car's centre, the rest of its rows behind it; None:
    three quarters of its length (rows x cell)."""
    start_s_m: float = 20.0
    """The ego car starts this far along the road, centred in its start lane."""
    desired_speed_mps: float = 15.0
    """The ego car's reference speed (the lane-change speed term and the expert's cruise speed)."""
    end_margin_m: float = 10.0
    """The finish line lies this far before the road's end."""
    off_road_margin_m: float = 0.0
    """Off the road once a corner of the ego car's box is this far beyond the edge."""
    max_time_s: float = 90.0

    def __post_init__(self) -> None:
        if isinstance(self.traffic, dict):  # make_env(traffic={...}) and Hydra's converted config
            self.traffic = build_traffic_config(self.traffic)
        grid = list(self.occupancy_grid)
        if grid and (len(grid) != 2 or any(not isinstance(n, int) or n < 1 for n in grid)):
            raise ValueError(f"occupancy_grid must be [] or [rows, cols] of positive integers, got {grid}")
        if grid and self.occupancy_ahead_m is None:
            self.occupancy_ahead_m = 0.75 * grid[0] * self.occupancy_cell_m
        if grid and not (self.occupancy_cell_m > 0 and 0 < self.occupancy_ahead_m <= grid[0] * self.occupancy_cell_m):
            raise ValueError(
                f"occupancy_cell_m must be > 0 and occupancy_ahead_m in (0, rows x cell = "
                f"{grid[0] * self.occupancy_cell_m} m], got {self.occupancy_cell_m} and {self.occupancy_ahead_m}"
            )


OVERTAKE_LAYOUTS = ("train", "test1", "test2", "test3", "test4", "test5")
"""``OvertakeConfig.layout`` values (``scenarios.overtake`` documents each)."""


@dataclass
class OvertakeConfig(MultiLaneConfig):
    """Overtaking (Hug-DRL): two lanes, slower and stopped vehicles, a finish line."""

    layout: str = "train"
    """One of ``OVERTAKE_LAYOUTS``: "train" or "test1" ... "test5" (``scenarios.overtake``)."""
    action_layout: str = "throttle_brake"
    traffic: TrafficConfig = field(default_factory=lambda: TrafficConfig(max_vehicles=8))
    start_lane: int = 0
    start_speed_mps: float = 10.0
    headway_gap_m: float = 20.0
    """The headway term grows as the gap ahead in the ego lane closes below this."""


@dataclass
class LaneChangeConfig(MultiLaneConfig):
    """Lane change in traffic (lane-change paper): a target lane, eqs. 6-8."""

    n_lanes: int = 3
    lane_width_m: float = 3.75
    action_layout: str = "accelerate_brake"
    road_length_m: List[float] = field(default_factory=lambda: [600.0, 800.0])
    traffic: TrafficConfig = field(default_factory=lambda: TrafficConfig(max_vehicles=20))
    start_speed_mps: float = 20.0
    desired_speed_mps: float = 25.0
    near_collision_m: float = 20.0
    """Eq. 8's near-collision distance D (20 m)."""
    road_preview_m: List[float] = field(default_factory=lambda: [10.0, 20.0, 30.0, 40.0, 50.0])
    """The paper's policy drove from a camera image that shows the lanes bend ahead; holding a lane on a
    250 m radius takes a steady steer of wheelbase / radius, 0.01 rad (a tenth of the preset's range),
    which the lidar's edge ranges show only faintly."""


def build_traffic_config(overrides: dict) -> TrafficConfig:
    """``TrafficConfig`` with ``overrides``; an unknown field raises naming it."""
    known = {f.name for f in fields(TrafficConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown traffic field(s) {unknown}; known fields: {sorted(known)}")
    return TrafficConfig(**overrides)


def build_config(config_class: type[ScenarioConfig], **overrides) -> ScenarioConfig:
    """``config_class`` with ``overrides``; an unknown field raises naming it."""
    known = {f.name for f in fields(config_class)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown {config_class.__name__} field(s) {unknown}; known fields: {sorted(known)}")
    cfg = config_class(**overrides)
    validate_config(cfg)
    return cfg


def _check_min_max(cfg: ScenarioConfig, name: str, rule: str, holds) -> None:
    """``cfg.<name>`` must be a ``[min, max]`` pair with min <= max and ``holds(min, max)`` (``rule``)."""
    pair = list(getattr(cfg, name))
    if len(pair) != 2 or not (pair[0] <= pair[1] and holds(*pair)):
        raise ValueError(f"{name} must be [min, max] with min <= max and {rule}, got {pair}")


def validate_config(cfg: ScenarioConfig) -> None:
    """Raise ValueError naming the field of an out-of-range value."""
    if cfg.action_layout not in ACTION_LAYOUTS:
        raise ValueError(f"action_layout must be one of {sorted(ACTION_LAYOUTS)}, got {cfg.action_layout!r}")
    positive = ["dt_s", "lidar_range_m", "lidar_scale_m", "max_time_s"]
    if isinstance(cfg, RaceConfig):
        positive += ["action_penalty_scale", "circuit_min_radius_m"]
    for name in positive:
        if not getattr(cfg, name) > 0:
            raise ValueError(f"{name} must be positive, got {getattr(cfg, name)}")
    for name, least in (("substeps", 1), ("frenet_window", 3), ("road_bank_size", 1)):
        if getattr(cfg, name) < least:
            raise ValueError(f"{name} must be >= {least}, got {getattr(cfg, name)}")
    _check_min_max(cfg, "road_length_m", "min > 0", lambda lo, hi: lo > 0)
    if cfg.lidar_rays < 0:
        raise ValueError(f"lidar_rays must be >= 0, got {cfg.lidar_rays}")
    if cfg.start_speed_mps < 0:
        raise ValueError(f"start_speed_mps must be >= 0, got {cfg.start_speed_mps}")
    if isinstance(cfg, RaceConfig):
        for name, least in (("stall_speed_mps", 0), ("stall_grace_steps", 0), ("laps", 1), ("sectors", 1)):
            if getattr(cfg, name) < least:
                raise ValueError(f"{name} must be >= {least}, got {getattr(cfg, name)}")
        if cfg.start_speed_min_mps is not None and not 0 <= cfg.start_speed_min_mps <= cfg.start_speed_mps:
            raise ValueError(
                f"start_speed_min_mps must be null or in [0, start_speed_mps={cfg.start_speed_mps}], "
                f"got {cfg.start_speed_min_mps}"
            )
        if cfg.expert not in RACE_EXPERTS:
            raise ValueError(f"expert must be one of {sorted(RACE_EXPERTS)}, got {cfg.expert!r}")
        _check_min_max(cfg, "circuit_anchors", "min >= 3", lambda lo, hi: lo >= 3)
        _check_min_max(cfg, "circuit_width_m", "min > 0", lambda lo, hi: lo > 0)
        if not 0.0 <= cfg.circuit_hairpin_probability < 1.0:
            raise ValueError(f"circuit_hairpin_probability must be in [0, 1), got {cfg.circuit_hairpin_probability}")
        _check_min_max(cfg, "circuit_handle_fraction", "0 < min, max < 1", lambda lo, hi: lo > 0 and hi < 1)
    if isinstance(cfg, TorConfig):
        if not 0.0 <= cfg.tor_min_fraction <= cfg.tor_max_fraction <= 1.0:
            raise ValueError(
                "need 0 <= tor_min_fraction <= tor_max_fraction <= 1, got "
                f"{cfg.tor_min_fraction}, {cfg.tor_max_fraction}"
            )
        if cfg.autopilot_speed_min_mps > cfg.autopilot_speed_max_mps:
            raise ValueError("autopilot_speed_min_mps must not exceed autopilot_speed_max_mps")
    if isinstance(cfg, MultiLaneConfig):
        _validate_multi_lane(cfg)


def _validate_multi_lane(cfg: MultiLaneConfig) -> None:
    if not 2 <= cfg.n_lanes <= MAX_LANES:
        raise ValueError(f"n_lanes must be in [2, {MAX_LANES}], got {cfg.n_lanes}")
    lo, hi = LANE_WIDTH_RANGE_M
    if not lo <= cfg.lane_width_m <= hi:
        raise ValueError(f"lane_width_m must be in [{lo}, {hi}] m, got {cfg.lane_width_m}")
    if not cfg.road_shapes or any(shape not in ROAD_SHAPES for shape in cfg.road_shapes):
        raise ValueError(f"road_shapes must be a non-empty subset of {list(ROAD_SHAPES)}, got {list(cfg.road_shapes)}")
    _check_min_max(cfg, "road_radius_m", "min > 0", lambda lo, hi: lo > 0)
    positive = ["ego_length_m", "ego_width_m", "gap_range_m", "desired_speed_mps", "end_margin_m"]
    positive += ["headway_gap_m"] if isinstance(cfg, OvertakeConfig) else []
    positive += ["near_collision_m"] if isinstance(cfg, LaneChangeConfig) else []
    for name in positive:
        if not getattr(cfg, name) > 0:
            raise ValueError(f"{name} must be positive, got {getattr(cfg, name)}")
    if any(not 0 < ahead < float("inf") for ahead in cfg.road_preview_m):
        raise ValueError(f"road_preview_m must hold positive finite distances (m), got {list(cfg.road_preview_m)}")
    if not 0 <= cfg.nearest_vehicles <= cfg.traffic.max_vehicles:
        raise ValueError(
            f"nearest_vehicles must be in [0, traffic.max_vehicles={cfg.traffic.max_vehicles}], "
            f"got {cfg.nearest_vehicles}"
        )
    if cfg.start_s_m + cfg.end_margin_m >= cfg.road_length_m[0]:
        raise ValueError(
            f"start_s_m + end_margin_m must be shorter than the shortest road, road_length_m[0]={cfg.road_length_m[0]}"
        )
    if isinstance(cfg, OvertakeConfig):
        if cfg.layout not in OVERTAKE_LAYOUTS:
            raise ValueError(f"layout must be one of {list(OVERTAKE_LAYOUTS)}, got {cfg.layout!r}")
        if not 0 <= cfg.start_lane < cfg.n_lanes:
            raise ValueError(f"start_lane must be in [0, n_lanes={cfg.n_lanes}), got {cfg.start_lane}")

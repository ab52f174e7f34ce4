"""Batched traffic: K vehicles per env slot as [B, K] tensors (padded by ``active``), pure torch
functions without Python loops over slots or vehicles; ``step_traffic`` and the sensing
functions compile with ``torch.compile(fullgraph=True)``.

Conventions: Frenet coordinates on the road bank's centre line (s along it, d positive left);
lanes 0 (rightmost) ... n_lanes - 1, all ``lane_width_m`` wide, centred on the reference line;
gaps bumper to bumper; n_lanes an int or a [B] int64 tensor; road_length_m and closed [B] (open
roads deactivate vehicles past the end, circuits wrap).

- ``state``: ``TrafficState`` (tensorclass [B, K]: s_m, d_m, lane, target_lane, speed_mps,
  heading_rad, length_m, width_m, kind, active, lane-change and MOBIL-timer fields, per-vehicle IDM
  and MOBIL parameters; ``.idm()``, ``.mobil()``, ``.is_car``, ``.is_static``, ``.changing_lane``),
  ``KIND_CAR / KIND_STOPPED_CAR / KIND_ROAD_WORK / KIND_CONE / KIND_MOVING_OBSTACLE``, ``KIND_NAMES``,
  ``IdmParams``, ``MobilParams``, ``place_vehicles(s_m [B, K], lane, speed_mps, n_lanes=, lane_width_m=,
  kind=, length_m=, width_m=, active=, decision_timer_s=, **driver)`` for hand-made scenes and fixed
  layouts, ``TYPICAL_DRIVER``, ``replace_fields``;
- ``lanes``: ``lane_center_d_m(lane, n_lanes, lane_width_m)``, ``lane_of_d(d_m, n_lanes, lane_width_m)``;
- ``config``: ``TrafficConfig`` (max_vehicles K, car/obstacle counts, obstacle kind weights, spawn span
  and cells, speed and size ranges, [timid, aggressive] driver parameters, MOBIL decision period);
- ``spawn``: ``spawn_traffic(stream, episode, cfg, road_length_m, closed, n_lanes, lane_width_m, ego_s_m,
  ego_lane, ego_speed_mps=None, ego_length_m=4.5, max_lanes=None, draw_base=DRAW_BASE)`` with
  ``rng.slot_uniform`` draws (a batch equals B batch-1 envs with the same streams);
- ``idm``: ``idm_acceleration(speed, lead_speed, gap_m, IdmParams)`` (gap inf = free road),
  ``idm_equilibrium_gap_m``, ``idm_desired_gap_m``, ``idm_free_acceleration``, ``IDM_MAX_DECEL_MPS2``;
- ``neighbors``: ``leader_and_follower`` (masked minima over [B, Q, J]), ``Others``, ``Neighbor``;
- ``mobil``: ``mobil_incentive``, ``mobil_accepts``, ``evaluate_sides``, ``choose_lane``;
- ``step``: ``EgoCar(s_m, d_m, speed_mps, length_m, width_m)`` [B] each; ``step_traffic(state, ego | None,
  lane_width_m, n_lanes, dt_s, road_length_m, closed, decision_period_s=1.0, min_decision_speed_mps=1.0)``;
  ``traffic_world_pose(bank, road_idx, state) -> (x, y, yaw)`` and ``traffic_world_velocity(state, yaw)
  -> (vx, vy)``, [B, K] each; ``occupancy_band``, ``lane_change_profile``;
- ``collision``: ``boxes_overlap(center_a [.., 2], yaw_a, half_a [.., 2], center_b, yaw_b, half_b)`` (SAT,
  touching counts), ``ego_collides(ego x, y, yaw, length, width, traffic x, y, yaw, length, width, active)
  -> [B]``, ``pairwise_overlaps -> [B, K, K]``.

What the ego car senses of the traffic (lane gaps, a box lidar, nearest-vehicle features, an
occupancy grid) is ``codriver.envs.scenarios.sensing``.
"""

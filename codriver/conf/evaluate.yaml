# codriver-eval: evaluate a trained run's policy (deterministic) on any scenario / road set / track.
#   codriver-eval checkpoint=outputs/<date>/<run> env=race track=<track CSV> episodes=8
#   codriver-eval checkpoint=<run dir> which=last heldout=false max_steps=3000
#   codriver-eval checkpoint=pretrained track=sprint   # the policy shipped in codriver/pretrained
#   codriver-eval --help                               # every key, the summarize and recover subcommands
# Writes <out> (default <run dir>/eval/<track or road set>_<which>/): summary.json, summary.md,
# episodes.png, episodes.mcap (Foxglove scenes), episode_<i>.gif and video.mcap (video_episodes=0: none);
# analysis=true adds the lap analysis (lap_analysis_<circuit>.png, .md, .json, .mcap).
defaults:
  - evaluate_schema
  - env: null          # env=<scenario> names the scenario; its fields come from the run
  - override hydra/job_logging: stdout
  - _self_

hydra:
  help:
    app_name: codriver-eval
    template: |-
      ${hydra.help.app_name}: evaluate a trained policy deterministically, summarise a sweep, recover a cut log.
      Every setting is a key=value argument, in the subcommands too.

      Subcommands:
        ${hydra.help.app_name} checkpoint=<run dir> [key=value ...]     evaluate (this help)
        ${hydra.help.app_name} summarize <multirun dir> [key=value ...] mean and interval per configuration of a sweep
        ${hydra.help.app_name} study <multirun dir> [key=value ...]     the Hug-DRL comparison of a hug_drl_study multirun
        ${hydra.help.app_name} recover <file.mcap> [out=<file.mcap>]    salvage the log of a killed run
        ${hydra.help.app_name} export <run dir> out=<policy.pt>         a run's policy as one small file
        ${hydra.help.app_name} reference track=<CSV or name> [line=min_curvature]  the car's reference lap time
        (${hydra.help.app_name} <subcommand> --help lists its keys)

      Config groups:
        env=race                 the scenario, to set its fields (env.<field>=...); must be the run's
        env=tor                  the take-over scenario (for a policy trained on env=tor)
        env=overtake             the overtaking scenario (for a policy trained on env=overtake; env.layout=test1 ...)
        env=lane_change          the lane-change scenario (for a policy trained on env=lane_change)

      Evaluation settings:
        checkpoint=<run dir>     a codriver-train run directory, an exported .pt policy, or pretrained
                                 (the race policy shipped in codriver/pretrained); required
        which=best               best | last: the run's checkpoint to evaluate
        track=null               a built-in track (sprint, club, twisty, flowing, grand_prix) or a track CSV
        heldout=true             without track: the held-out road bank (false: the training bank)
        env_overrides={}         any other scenario field: +env_overrides.max_time_s=120
        episodes=8               episodes, one per env slot
        max_steps=6000           steps per episode at most (20 Hz)
        seed=12345               seeds the roads and starts
        device=cpu               cpu | cuda | cuda:<i> | auto
        scenes=4                 episodes drawn as Foxglove scenes into episodes.mcap (0: no file)
        plots=true               episodes.png: the paths and speed profiles (false: no figure)
        video_episodes=1         episodes filmed into episode_<i>.gif and video.mcap (0: no video)
        video_stride=2           film every <n>th step
        video_size_px=256        side of the square video frames, pixels
        analysis=false           race: lap analysis of the first episode per circuit against the car's
                                 reference lap (lap_analysis_<circuit>.png, .md, .json, .mcap + Foxglove layout)
        out=null                 output dir; default <run dir>/eval/<track or roads>_<which>,
                                 for a .pt policy ./eval/<file stem>_<track or roads>

      Writes summary.json, summary.md, episodes.png, episodes.mcap, episode_<i>.gif and video.mcap into
      out and prints the table; on a fixed track the summary carries lap_time_ratio (lap time over the
      car's centre-line reference lap).

      Examples:
        ${hydra.help.app_name} checkpoint=pretrained track=sprint
        ${hydra.help.app_name} checkpoint=outputs/<date>/<run> track=club episodes=4
        ${hydra.help.app_name} checkpoint=pretrained track=<track CSV> episodes=1 analysis=true
        ${hydra.help.app_name} checkpoint=outputs/<date>/<run> which=last heldout=false
        ${hydra.help.app_name} checkpoint=outputs/<date>/<run> env=race env.lidar_range_m=200
        ${hydra.help.app_name} summarize multirun/<date>/<time> metric=eval/laps
        ${hydra.help.app_name} recover outputs/<date>/<run>/run.mcap
        ${hydra.help.app_name} export outputs/<date>/<run> out=race_ppo.pt
  run:
    dir: .
  output_subdir: null
  job:
    name: evaluate

# codriver-train: the default experiment (PPO on the race scenario, procedural circuits).
#   codriver-train                                  # defaults below
#   codriver-train algo=td3 collector.num_envs=64   # switch a group, override a key
#   codriver-train +experiment=smoke                # a preset (conf/experiment/*.yaml)
#   codriver-train -m algo=ppo,td3 seed=0,1,2 hydra/launcher=joblib
defaults:
  - train_schema
  - env: race
  - optional eval_env: ${env}   # per-scenario evaluation overrides (conf/eval_env/)
  - network: fast
  - collector: sync
  - logger: mcap
  - human: none        # before algo: guided algorithms switch it (override /human)
  - algo: ppo
  - _self_
  - scale: full        # scale=smoke: seconds-long runs of any algo (after _self_: it wins)
  - optional scale_algo: ${scale}_${algo}

seed: 0
device: auto
total_frames: 35_000_000  # frames to collect; the learning rate decays over them
max_wall_s: 1800         # wall-clock limit of the run from its start (pre-training included), s: it stops (and saves)
torch_threads: null
resume: null

eval:
  every_frames: 1_000_000
  episodes: 8
  max_steps: 4000
  seed: 12345
  scenes: 2

checkpoint:
  every_frames: 2_000_000
  save_replay_buffer: true
  best_metric: eval/return   # higher is better; -eval/<name>: lower is (-eval/lap_time_ratio)

hydra:
  help:
    app_name: codriver-train
    template: |-
      ${hydra.help.app_name}: train a driving policy (also python -m codriver.train).
      Every setting is a key=value override; a group is switched with group=option.

      Config groups (default first):
        env=race                 closed-circuit racing: laps, progress reward, procedural circuits (race paper)
        env=tor                  take-over: open road, autopilot, then a take-over request (thesis)
        env=overtake             Hug-DRL's overtaking: two lanes, slower and stopped vehicles, a finish line
        env=lane_change          lane change in IDM/MOBIL traffic to a target lane (lane-change paper eqs. 6-8)
        algo=ppo                 PPO with GAE and linear lr decay (race paper Tables A.3/A.5)
        algo=td3                 TD3: twin critics, delayed actor, soft targets (Fujimoto et al.)
        algo=hug_td3             Hug-DRL: TD3 with real-time human guidance (Wu et al. eqs. 8-9)
        algo=iarl_td3            IA-RL: TD3 with a constant imitation weight on human-guided samples
        algo=hirl_td3            HI-RL: TD3 on the executed actions, -10 reward at each intervention
        algo=bc                  behavioural cloning of the scenario expert's (or saved) demonstrations
        algo=gail_ppo            GAIL discriminator + PPO on extrinsic + GAIL reward (thesis)
        network=fast             two 128-wide tanh layers per network, initial action std 0.37
        network=lane_change      separate actor and critic MLPs 500-300-100, tanh (lane-change paper)
        network=lane_change_cnn  the same behind a CNN over the traffic occupancy grid (env.occupancy_grid=[64,24])
        network=race_paper       300-600-600 ReLU trunk shared by policy and value (race paper)
        collector=sync           one batched env stepped in this process: num_envs x steps_per_env
        collector=multi_sync     num_workers processes, each with its own batched env
        logger=mcap              run.mcap in the run directory: scalars, config, git revision, scenes
        logger=csv               TorchRL's CSVLogger: csv/scalars/*.csv in the run directory
        logger=tensorboard       TorchRL's TensorboardLogger (pip install "codriver[tensorboard]")
        logger=none              no log file; the console progress stays
        human=none               nobody guides the agent (guided algorithms switch it to simulated)
        human=simulated          scripted human: the scenario's expert takes over when the agent deviates
        human=keyboard           you, at the keyboard in a live window, paced to real time (codriver[human])
        human=wheel              you, at a steering wheel with pedals in a live window (codriver[human])
        human=population         study participants: the expert with a delay, noise, bias, misses, fatigue
        study_method=hug_td3     (in +experiment=hug_drl_study) Hug-DRL guided by the participants
        study_method=hug_td3_code  Hug-DRL in the released code's form (algo.loss.form=code)
        study_method=iarl_td3    IA-RL guided by the participants
        study_method=iarl_td3_code IA-RL in the released code's form (algo.loss.form=code)
        study_method=hirl_td3    HI-RL guided by the participants
        study_method=td3         vanilla TD3, unguided
        study_scale=full         (in +experiment=hug_drl_study) 50 000 frames per run, 16 test episodes
        study_scale=short        sized for about 40 min on 2 cores (see its file), 40 slots, one per participant
        study_scale=small        minutes per run: checks the study end to end
        scale=full               the chosen groups' sizes as they are
        scale=smoke              seconds-long runs of any algo: small batches, evaluations, road banks
        hydra/launcher=basic     Hydra's sequential launcher (with -m: one job after the other)
        hydra/launcher=joblib    parallel jobs on this machine (hydra.launcher.n_jobs=<N>)
        hydra/launcher=slurm     SLURM jobs through submitit (pip install "codriver[slurm]")

      Presets (add with +experiment=<name>):
        +experiment=smoke        the default experiment in seconds (tests, CI, trying a config)
        +experiment=race_paper   the race paper's PPO as published (slow on CPU)
        +experiment=race_limit   the default race run longer (140 M frames, 256-wide networks; 3 h guard)
        +experiment=race_specialist env.track=<CSV>  PPO on one real circuit, best = fastest lap (60 min)
        +experiment=race_td3     TD3 on the race scenario
        +experiment=hug_drl      Hug-DRL on the race scenario with the simulated human
        +experiment=tor_ppo      PPO on the take-over scenario
        +experiment=tor_gail     GAIL + BC + PPO on the take-over scenario, ML-Agents' settings (thesis)
        +experiment=tor_study    one leave-one-out fold of the take-over study (algo.demonstrations.held_out=P01..P12)
        +experiment=overtake_td3 TD3 on the overtaking scenario (env.layout=test1 ... test5 to test)
        +experiment=hug_drl_study  Hug-DRL's study: 4 methods x 2 forms (TD3, HI-RL once) x 5 seeds, then the test layouts
        +experiment=lane_change_ppo  PPO with the lane-change paper's 500-300-100 tanh networks

      Hyper-parameter presets (add with +hparams=<name>):
        +hparams=hug_drl_code    Hug-DRL's released script: gamma 0.95, tau 0.001, batch 128, lr 2e-4/5e-4
        +hparams=td3_standard    TD3's reference implementation: gamma 0.99, tau 0.005, batch 256, lr 3e-4
        +hparams=ml_agents_ppo   the thesis' ML-Agents PPO: gamma 0.99, entropy 0.005, 3 x 512, batch 2024/20240

      Top-level settings:
        seed=0                   seeds the env, the networks and the samplers
        device=auto              auto | cpu | cuda | cuda:<i>
        total_frames=35_000_000  env frames to collect; the learning rate decays over them
        max_wall_s=1800          stop (with a checkpoint) after this many seconds; null: no limit
        torch_threads=null       CPU threads; null: the cores divided among parallel sweep jobs
        resume=<run dir>         continue a stopped run in its own directory
        env.<field>=...          any scenario field, e.g. env.lidar_rays=9 env.track=sprint
        algo.<field>=...         the algorithm's hyper-parameters, e.g. algo.lr=1e-4 algo.epochs=8
        algo.compile_update=true torch.compile the losses (PPO, TD3 family); default false, see docs/results.md
        algo.pretrain.enabled=true  clone the scenario's expert before PPO or TD3 starts
                                 (algo.pretrain.demonstrations.noise_std=0.3: DART demonstrations;
                                 algo.pretrain.dagger.rounds=2: DAgger rounds on the clone's own states)
        network.<field>=...      layer sizes and activation, e.g. network.actor=[256,256]
        network.precision=bfloat16  bf16 hidden layers (autocast), fp32 heads and weights; see docs/results.md
        collector.<field>=...    batch: collector.num_envs=64 collector.steps_per_env=32
        logger.<field>=...       e.g. logger.flush_every_s=10
        human.<field>=...        the simulated human, e.g. human.delay_steps=4
        obs_norm.<field>=...     observation standardisation: obs_norm.enabled=false
        progress.<field>=...     console progress: progress.enabled=false progress.log_every_s=30
        eval.<field>=...         periodic evaluation: eval.every_frames=1_000_000 eval.episodes=8
        checkpoint.<field>=...   checkpoint.every_frames=2_000_000 checkpoint.save_replay_buffer=false

      Examples:
        ${hydra.help.app_name}                                     # PPO on the race scenario
        ${hydra.help.app_name} +experiment=smoke                   # seconds long
        ${hydra.help.app_name} algo=td3 collector.num_envs=64      # switch a group, override a key
        ${hydra.help.app_name} -m algo=ppo,td3 seed=0,1,2 hydra/launcher=joblib   # a parallel sweep
        ${hydra.help.app_name} resume=outputs/<date>/<run>         # continue a stopped run
        ${hydra.help.app_name} --cfg job --resolve                 # print the whole composed config
        ${hydra.help.app_name} --hydra-help                        # Hydra's own flags

      The run directory (printed at start and end) receives run.mcap, checkpoints/{best,last}.pt and
      .hydra/; evaluate it with: codriver-eval checkpoint=<run dir>
  job:
    name: train
    config:
      override_dirname:
        exclude_keys: [resume, hydra.launcher.n_jobs, torch_threads]
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${hydra:runtime.choices.env}_${hydra:runtime.choices.algo}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}   # e.g. algo=td3,seed=1

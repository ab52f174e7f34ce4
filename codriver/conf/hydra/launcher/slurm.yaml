# SLURM through hydra-submitit-launcher (pip install "codriver[slurm]"):
#   codriver-train -m hydra/launcher=slurm hydra.launcher.partition=<p> algo=ppo,td3 seed=0,1,2
# Edit the resources below for your cluster (or override them on the command line).
defaults:
  - submitit_slurm
timeout_min: 240
cpus_per_task: 4
gpus_per_node: 0
tasks_per_node: 1
mem_gb: 16
nodes: 1

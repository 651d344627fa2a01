# Beyond the demonstrations' latent space: mi-gplvm-adaptive against the paper's method and the
# baselines on bowl positions 4 cm from the default one (the shipped demos are for the default
# bowl). Chosen before any tuning and never tuned on (tuning used the bowl [0.578, 0.022, 0.02]
# with seeds 100-102, and PointReachTask):
#   E1 [0.59, 0.05, 0.02]   (+4 cm in x)
#   E2 [0.55, 0.09, 0.02]   (+4 cm in y)
#   E3 [0.51, 0.05, 0.02]   (-4 cm in x)
# Seeds 0-9. 10 seed + 90 search executions per run. One sweep over bowls x methods x seeds:
#   torchlatent sweep experiments/configs/beyond.yaml          # runs/beyond/E1/<method>/seed<k>, ...
# Ablations (each part of mi-gplvm-adaptive switched in turn): experiments/configs/beyond_ablations.yaml
# Report: python experiments/beyond.py report runs/beyond
seed: 0
budget: 90
task:
  name: feeding
  n_demos: 50
  demos: default
method:
  n_basis: 11
  n_seed: 10
  mi_gplvm: {latent_dim: 4, kappa: 1.0}
  reps: {batch: 10}
output:
  dir: runs/beyond
  plots: false
sweep:
  methods: [mi-gplvm-adaptive, mi-gplvm, reps, turbo-full, cmaes, bo-full]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  reps_epsilons: [1.0]
  workers: 2
  variants:
    E1: {task.bowl: [0.59, 0.05, 0.02]}
    E2: {task.bowl: [0.55, 0.09, 0.02]}
    E3: {task.bowl: [0.51, 0.05, 0.02]}

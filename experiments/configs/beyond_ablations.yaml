# Ablations of mi-gplvm-adaptive on bowl E1 of beyond.yaml ([0.59, 0.05, 0.02]), seeds 0-2,
# 10 seed + 90 search executions: each part of the method switched, one at a time, against its
# defaults (refit every 10 tells, trust region, log rewards, no off-manifold exploration, MAP GPLVM).
# The full method's runs are those of beyond.yaml (runs/beyond/E1/mi-gplvm-adaptive).
#   torchlatent sweep experiments/configs/beyond_ablations.yaml
#   python experiments/beyond.py report runs/beyond
seed: 0
budget: 90
task:
  name: feeding
  bowl: [0.59, 0.05, 0.02]
  n_demos: 50
  demos: default
method:
  n_basis: 11
  n_seed: 10
output:
  dir: runs/beyond
  plots: false
sweep:
  methods: [mi-gplvm-adaptive]
  seeds: [0, 1, 2]
  workers: 2
  variants:
    E1-no-refit: {method.mi_gplvm_adaptive.refit_every: 0}             # step 1 off
    E1-residual: {method.mi_gplvm_adaptive.explore: residual}          # step 2 on: latent point + residual
    E1-full: {method.mi_gplvm_adaptive.explore: full}                  # step 2 on: the whole weight space
    E1-no-trust-region: {method.mi_gplvm_adaptive.trust_region: false} # step 3 off: the whole box
    E1-bayesian: {method.mi_gplvm_adaptive.gplvm: bayesian}            # step 4 on: Bayesian GPLVM
    E1-no-log: {method.mi_gplvm_adaptive.reward_transform: none}       # the surrogate on R itself

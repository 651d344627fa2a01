seed: 0
budget: 2
task:
  name: feeding
  bowl:
  - 0.55
  - 0.05
  - 0.02
  space: cartesian
  robot: wam
  ee: ''
  n_demos: 12
  demos: default
  demo_seed: 0
  target: ''
  options: {}
  demo_rewards: ''
  reward: ''
  on_failure: penalise
  workers: 1
method:
  name: mi-gplvm
  n_basis: 11
  n_seed: 3
  batch_size: 1
  mi_gplvm:
    latent_dim: 2
    kappa: 1.0
    weighting: sqrt
    mi_floor: 0.05
    mi_estimator: binned
    mi_correction: permutation
    surrogate_refit_every: 1
    batch_acquisition: greedy
  gplvm:
    latent_dim: 4
    kappa: 1.0
    mi_floor: 0.05
    mi_estimator: binned
    mi_correction: permutation
    surrogate_refit_every: 1
    batch_acquisition: greedy
  mi_gplvm_adaptive:
    latent_dim: 4
    kappa: 1.0
    weighting: sqrt
    mi_floor: 0.05
    mi_estimator: binned
    mi_correction: permutation
    surrogate_refit_every: 1
    batch_acquisition: greedy
    refit_every: 10
    refit_iter: 50
    rank_k: 0.1
    explore: none
    residual_dim: 4
    residual_range: 2.0
    box_margin: 0.25
    trust_region: true
    failure_tolerance: 0
    gplvm: map
    reward_transform: log
  bo_full:
    kappa: 1.0
    acquisition: ucb
    surrogate: gp
  cmaes:
    sigma: 1.0
    popsize: 0
  reps:
    epsilon: 0.25
    batch: 10
    shrinkage: 0.5
  turbo_full:
    n_candidates: 1000
    failure_tolerance: 0
    length_init: 0.8
    box_margin: 0.0
warm_start: []
via_point_hint: false
output:
  dir: /tmp/oldrun
  plots: false
sweep:
  methods:
  - mi-gplvm
  seeds:
  - 0
  workers: 2
  reps_epsilons:
  - 0.25
  - 1.0
  backend: local
  address: ''
  variants: {}
reprojection:
  n_splits: 10
  train_fraction: 0.7
contextual:
  earlier_bowls: []
  earlier_budget: 30
  new_bowl_seed: 0
  new_bowl_distance:
  - 0.02
  - 0.06
  scratch_executions: 50
  warm_executions: 20
  stop_distance: 0.003
  new_bowl_methods: []
  variants:
  - scratch
  - warm
  - warm+hint
  walking_bowls: []
  walking_seeds:
  - 0
  walking_stop_distance: 0.01

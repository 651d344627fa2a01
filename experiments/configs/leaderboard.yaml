# The leaderboard: every registered method on problems of both kinds (the answer on the demos'
# manifold, and off it). Problems, seeds, budgets and settings were fixed in this file BEFORE any
# tuning of mi-gplvm-hybrid and are never tuned on.
#
#   python experiments/leaderboard.py run [--problems V1,V2] [--methods bo-full,...]   # resumable
#   python experiments/leaderboard.py report runs/leaderboard                            # one table
#
# Problems (sweep variants; runs/leaderboard/<problem>/<method>/seed<k>), seeds 0-9 each:
#   V1, V2, V3  few-demo via-point (torchlatent/tasks/via_point.py, 2-D stroke demos from the seeded
#               generator): the path must pass a point via_offset off the demos' mean path at
#               via_phase; 3 seed + 27 search executions; latent methods at latent_dim 2.
#                 V1  arc,     7 demos, demo seed 11, phase 0.30, 5 mm off (best demo 0.96 mm)
#                 V2  s-curve, 6 demos, demo seed 12, phase 0.55, 4 mm off (best demo 0.85 mm)
#                 V3  loop,    9 demos, demo seed 13, phase 0.70, 6 mm off (best demo 1.22 mm)
#   R           PointReachTask, target (0.5, 0, -0.042): 2 cm below the lowest executed point of
#               every one of the 50 demos of PointReachTask() (experiments/data/leaderboard/
#               reach_demos.npy = PointReachTask().demonstrations(50, seed=0)); 10 seed + 50 search.
#   E1, E2, E3  feeding, the bowls of beyond.yaml (4 cm from the demos' bowl); 10 seed + 90 search.
#   new-bowl    a new bowl after three learned bowls (the `contextual` section below, as
#               contextual.yaml): the earlier bowls learned by mi-gplvm (10 seed + 30 search each),
#               then per seed a new bowl 2-6 cm away, learned from scratch and warm-started, by
#               mi-gplvm, mi-gplvm-adaptive and mi-gplvm-hybrid (experiments/contextual.py).
#
# Tuning (mi-gplvm-hybrid's designs and defaults) used ONLY these, never the problems above:
#   via-point   T1 wave, 8 demos, demo seed 201, phase 0.45, 5 mm; T2 hook, 6 demos, demo seed 202,
#               phase 0.60, 7 mm; T3 arc, 10 demos, demo seed 203, phase 0.65, 3 mm
#   reach       target (0.47, 0.03, -0.042) (same demos)
#   feeding     bowl [0.578, 0.022, 0.02] (beyond.yaml's tuning bowl)
#   new-bowl    the three earlier bowls of the `contextual` section, new bowls drawn with
#               new_bowl_seed 7 (not 2026), seeds 100-105, warm-started only
#   seeds 100-102 on all of them (100-105 where docs/methods.md says so).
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
  dir: runs/leaderboard
  plots: false
sweep:
  methods: [mi-gplvm-hybrid, mi-gplvm-adaptive, mi-gplvm, gplvm, reps, cmaes, turbo-full, bo-full]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  reps_epsilons: [1.0]
  workers: 2
  variants:
    V1: &via
      task.name: via-point
      task.n_demos: 7
      task.demo_seed: 11
      task.options.shape: arc
      task.options.via_phase: 0.3
      task.options.via_offset: 0.005
      budget: 27
      method.n_seed: 3
      method.mi_gplvm.latent_dim: 2
      method.gplvm.latent_dim: 2
      method.mi_gplvm_adaptive.latent_dim: 2
      method.mi_gplvm_hybrid.latent_dim: 2
    V2:
      <<: *via
      task.n_demos: 6
      task.demo_seed: 12
      task.options.shape: s-curve
      task.options.via_phase: 0.55
      task.options.via_offset: 0.004
    V3:
      <<: *via
      task.n_demos: 9
      task.demo_seed: 13
      task.options.shape: loop
      task.options.via_phase: 0.7
      task.options.via_offset: 0.006
    R:
      task.name: point-reach
      task.bowl: [0.5, 0.0, -0.042]
      task.demos: experiments/data/leaderboard/reach_demos.npy
      budget: 50
    E1: {task.bowl: [0.59, 0.05, 0.02]}
    E2: {task.bowl: [0.55, 0.09, 0.02]}
    E3: {task.bowl: [0.51, 0.05, 0.02]}
contextual:
  earlier_bowls: [[0.550, 0.085, 0.02], [0.520, 0.033, 0.02], [0.580, 0.033, 0.02]]
  earlier_budget: 30
  new_bowl_seed: 2026
  new_bowl_distance: [0.02, 0.06]
  scratch_executions: 50
  warm_executions: 20
  stop_distance: 0.003
  new_bowl_methods: [mi-gplvm, mi-gplvm-adaptive, mi-gplvm-hybrid]
  variants: [scratch, warm]
  walking_bowls: []

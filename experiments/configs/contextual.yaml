# A new bowl position in a handful of executions (experiments/contextual.py).
# Run:  python experiments/contextual.py experiments/configs/contextual.yaml
# (a) three earlier bowls learned from scratch with 40 executions each; for each seed a new bowl
#     2-6 cm from every one of them, learned from scratch, warm-started from the three, and
#     warm-started with the ProMP conditioned on the new bowl as first proposal ("hint");
# (b) the walking bowl: six positions in order, each warm-started from all positions before it.
# Bowls and seeds were fixed before any run and not tuned on.
seed: 0
task:
  name: feeding
  n_demos: 50
  demos: default
method:
  name: mi-gplvm
  n_basis: 11
  n_seed: 10
  mi_gplvm: {latent_dim: 4, kappa: 1.0}
output:
  dir: runs/contextual
  plots: false
sweep:
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]   # seed k learns new bowl k
  workers: 2
contextual:
  # an equilateral triangle (6 cm sides) around the shipped demos' bowl (0.55, 0.05, 0.02)
  earlier_bowls: [[0.550, 0.085, 0.02], [0.520, 0.033, 0.02], [0.580, 0.033, 0.02]]
  earlier_budget: 30          # 10 seed + 30 search = 40 executions each
  new_bowl_seed: 2026
  new_bowl_distance: [0.02, 0.06]
  scratch_executions: 50
  warm_executions: 20
  stop_distance: 0.003
  new_bowl_methods: [mi-gplvm]  # learn the new bowls; e.g. [mi-gplvm, mi-gplvm-adaptive]
  variants: [scratch, warm, warm+hint]
  # 4 cm steps around a circle of radius 4 cm about the demos' bowl
  walking_bowls: [[0.590, 0.050, 0.02], [0.570, 0.085, 0.02], [0.530, 0.085, 0.02],
                  [0.510, 0.050, 0.02], [0.530, 0.015, 0.02], [0.570, 0.015, 0.02]]
  walking_seeds: [0, 1, 2]
  walking_stop_distance: 0.01  # the walking bowl counts executions to 1 cm

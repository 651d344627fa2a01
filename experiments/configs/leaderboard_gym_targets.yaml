# The Gymnasium leaderboard problem (leaderboard_gym.yaml: Reacher-v5, episode seed 7, 20 demos of
# the shipped demonstrator, every registered method, seeds 0-9, 10 seed + 20 search executions)
# in mode `targets`: the ProMP is the 50-step path of the two joint angles, tracked by the default
# PD law (PDController(kp=0.5, kd=5.0, angular=True)); everything else as there. Fixed before
# running, written after the `actions` sweep had run (its results were seen; nothing was changed).
#   nice -n 10 env OMP_NUM_THREADS=1 torchlatent sweep experiments/configs/leaderboard_gym_targets.yaml
#   python experiments/leaderboard_gym.py runs/leaderboard_gym_targets > experiments/results/leaderboard_gym_targets.md
seed: 0
budget: 20
task:
  name: gymnasium
  env: Reacher-v5
  mode: targets
  options: {seed: 7}
  n_demos: 20
  demos: generate
  demo_seed: 0
method:
  n_basis: 11
  n_seed: 10
output:
  dir: runs/leaderboard_gym_targets
  plots: false
sweep:
  methods: [mi-gplvm, gplvm, mi-gplvm-adaptive, reps, cmaes, turbo-full, bo-full]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  reps_epsilons: [0.25, 1.0]
  workers: 2

# Leaderboard problem on a Gymnasium env: Reacher-v5 (gymnasium's MuJoCo 2-link arm), mode
# `actions` (the ProMP is the 50-step open-loop torque sequence, 2 DoF x 11 basis = 22 weights).
# Every registered method, seeds 0-9, 10 seed + 20 search executions, each method at its defaults.
# (A first launch with 10 + 30 was stopped after 3 minutes, before any run had finished, because
# the 80 runs would not have finished in the session on this shared 2-core machine.)
# Fixed before any run of this sweep and never tuned on: episode seed 7 (target and initial arm
# pose; the demonstrator's gains and the tests used episode seeds 0-4), 20 demonstrations of the
# shipped scripted noisy demonstrator (ReacherDemonstrator, demo seed 0).
#   nice -n 10 env OMP_NUM_THREADS=1 torchlatent sweep experiments/configs/leaderboard_gym.yaml
#   python experiments/leaderboard_gym.py runs/leaderboard_gym > experiments/results/leaderboard_gym.md
seed: 0
budget: 20
task:
  name: gymnasium
  env: Reacher-v5
  mode: actions
  options: {seed: 7}
  n_demos: 20
  demos: generate
  demo_seed: 0
method:
  n_basis: 11
  n_seed: 10
output:
  dir: runs/leaderboard_gym
  plots: false
sweep:
  methods: [mi-gplvm, gplvm, mi-gplvm-adaptive, reps, cmaes, turbo-full, bo-full]
  seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  reps_epsilons: [0.25, 1.0]
  workers: 2

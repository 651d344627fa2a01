# Reprojection study of the MI weighting (paper Figs. 3-6), README section "Reprojection study".
#   python experiments/reprojection_study.py experiments/configs/reprojection_study.yaml [key=value ...]
# Every setting is fitted on 70 % of the 50 shipped demos (Q = 4) and scored on the other 30 % (outer
# split); the selection uses inner splits of the training demos only. Options of a setting: model
# (mi | supervised | promp), weighting (none | sqrt | linear | square: M^0, M^0.5, M^1, M^2), mi_floor,
# mi (options of torchlatent.mutual_information), relevance (mi | ard), normalisation (global | column),
# reward_weight and reward_target (score | reward) of the supervised GPLVM. Defaults: the paper's
# MI-GPLVM as shipped (binned, max(2, floor(sqrt(N / 5))) = 2 equal-frequency bins at N = 35,
# permutation correction, sqrt, floor 0.05).
seed: 0
demo_seed: 0            # the demonstrator of the shipped demos
pool_seed: 1            # a second, generated set of demos of the same demonstrator (demo-count study)
n_basis: 11
latent_dim: 4
n_splits: 2             # outer splits (compute-bound: each split is 2 x 26 GPLVM fits)
train_fraction: 0.7
inner_fraction: 0.7     # inner split of the 35 training demos: 24 fit / 11 selection
workers: 2
output: runs/reprojection_study                     # fits cache and summary.json
results: experiments/results/reprojection_study     # .json (records) and .md (tables)
figure: docs/figures/reprojection_study.png
# Reprojection for a subset of the bin counts and k; the rank-stability table (stability) has them all.
settings:
  promp: {model: promp}                      # no latent model: the ProMP fit itself (the floor)
  gplvm: {weighting: none}
  mi-gplvm: {}                               # = binned equal-frequency, 2 bins at N = 35 (3 at N = 50)
  freq-b3: {mi: {bins: 3}}
  freq-b5: {mi: {bins: 5}}
  freq-b8: {mi: {bins: 8}}
  width-b2: {mi: {bins: 2, binning: equal-width}}
  width-b4: {mi: {bins: 4, binning: equal-width}}
  width-b6: {mi: {bins: 6, binning: equal-width}}
  width-b8: {mi: {bins: 8, binning: equal-width}}
  knn-k3: {mi: {estimator: knn, k: 3}}
  knn-k5: {mi: {estimator: knn, k: 5}}
  knn-k10: {mi: {estimator: knn, k: 10}}
  freq-b3-raw: {mi: {correction: null}}      # corrections: see also the rank-stability table
  mi-gplvm-p1: {weighting: linear}
  mi-gplvm-p2: {weighting: square}
  knn-k5-p1: {weighting: linear, mi: {estimator: knn, k: 5}}
  knn-k5-p2: {weighting: square, mi: {estimator: knn, k: 5}}
  mi-gplvm-floor0: {mi_floor: 0.0}
  mi-gplvm-floor0.2: {mi_floor: 0.2}
  gplvm-column: {weighting: none, normalisation: column}
  mi-gplvm-column: {normalisation: column}
  ard-p0.5: {relevance: ard}
  ard-p1: {relevance: ard, weighting: linear}
  supervised-l1: {model: supervised, reward_weight: 1}
  supervised-l5: {model: supervised, reward_weight: 5}
  supervised-l20: {model: supervised, reward_weight: 20}
demo_counts: [20, 35, 50, 100, 200]
demo_count_splits: 2
demo_count_settings: [promp, gplvm, mi-gplvm, selected]   # selected: the inner-CV choice
stability:
  n_subsamples: 10
  fraction: 0.8          # subsamples of 80 % of the demos, without replacement
  corrections: [permutation, miller-madow, null]
  reference: {estimator: knn, k: 5}   # M of the whole 200-demo pool
  count_estimators: [binned-default, knn-k5]
  estimators:
    binned-default: {}
    freq-b2: {bins: 2}
    freq-b3: {bins: 3}
    freq-b4: {bins: 4}
    freq-b5: {bins: 5}
    freq-b6: {bins: 6}
    freq-b7: {bins: 7}
    freq-b8: {bins: 8}
    width-b2: {bins: 2, binning: equal-width}
    width-b3: {bins: 3, binning: equal-width}
    width-b4: {bins: 4, binning: equal-width}
    width-b5: {bins: 5, binning: equal-width}
    width-b6: {bins: 6, binning: equal-width}
    width-b7: {bins: 7, binning: equal-width}
    width-b8: {bins: 8, binning: equal-width}
    knn-k3: {estimator: knn, k: 3}
    knn-k4: {estimator: knn, k: 4}
    knn-k5: {estimator: knn, k: 5}
    knn-k6: {estimator: knn, k: 6}
    knn-k7: {estimator: knn, k: 7}
    knn-k8: {estimator: knn, k: 8}
    knn-k9: {estimator: knn, k: 9}
    knn-k10: {estimator: knn, k: 10}

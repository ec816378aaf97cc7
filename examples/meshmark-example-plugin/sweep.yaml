# The example plugin's method and attack in a sweep, beside a built-in (after
# `pip install -e examples/meshmark-example-plugin`):
#   meshmark run examples/meshmark-example-plugin/sweep.yaml --jobs 2 --out results/example-local
#   meshmark run examples/meshmark-example-plugin/sweep.yaml --jobs 2 --out results/example-dask --scheduler ...
name: example-plugin
seed: 3
trials: 2
models: [pymeshlab:cow]
methods:
  - name: example_radial
  - name: cho2007_mean
    params: {n_bits: 16}
keys: 2
attacks:
  - name: none
  - name: example_jitter
    levels: {amplitude: [0.0005, 0.002]}
  - name: noise_uniform
    levels: {amplitude: [0.001]}
metrics: [mrms]
attack_metrics: [mrms]
null_runs: {wrong_keys: 1}
plots: false

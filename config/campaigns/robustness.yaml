# The robustness study of docs/tuning.md (bench/robustness.py): the shipped gains
# (config/hsv_params.yaml) against the paper set, two more corner cases and 20
# seeded random ±40 % cases, 200 s each, with one thing changed at a time.
#
#   hsv campaign --spec config/campaigns/robustness.yaml --out runs/robustness
#   .venv/bin/python bench/robustness.py          # the same, summarised per variant
cases: [nominal, plus40, minus40, thrust_low_drag_high, moment_low_lift_high, thrust_low, lift_low_drag_high,
        random0-19]
duration: 200
variants:
  baseline (config/hsv_params.yaml): {}
  all r x 0.5: {r_V: 0.26025, r_gamma: 76900000.0, r_Q: 5.31}
  all r x 3: {r_V: 1.5614999999999999, r_gamma: 461400000.0, r_Q: 31.86}
  lambda 10: {lam: 10.0}
  lambda 40: {lam: 40.0}
  h prefilter wn 0.1: {h_wn: 0.1}
  V prefilter wn 0.06: {V_wn: 0.06}
  command filter 15 rad/s: {command_filter_wn: 15.0}

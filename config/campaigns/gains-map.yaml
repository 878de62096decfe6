# Where the gains work: the regressor-filter pole lambda from 12 to 40 rad/s and the
# velocity adaptation gain r_V from 0.25x to 4x of the shipped value (Latin
# hypercube), each point flown for the paper set, 200 s. map.png shows the edge of
# the region of convergence (docs/tuning.md: lambda is the most sensitive parameter).
#
#   hsv campaign --spec config/campaigns/gains-map.yaml --out runs/gains-map
cases: [nominal, plus40, minus40, thrust_low_drag_high, moment_low_lift_high]
sample:
  lam: [12.0, 40.0]
  r_V: [0.130125, 2.082]
samples: 40
seed: 11
sampling: lhs
duration: 200

# Where the adaptation gains work: r_V and r_Q scaled from 0.25x to 4x of the shipped
# values (Latin hypercube), each point flown for the paper set, 200 s. report.md and
# map.png show the region of convergence.
#
#   hsv campaign --spec config/campaigns/gains-map.yaml --out runs/gains-map
cases: [nominal, plus40, minus40, thrust_low_drag_high, moment_low_lift_high]
sample:
  r_V: [0.130125, 2.082]
  r_Q: [2.655, 42.48]
samples: 40
seed: 11
sampling: lhs
duration: 200

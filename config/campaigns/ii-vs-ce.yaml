# The comparison of docs/comparison.md: the paper's I&I controller (ii), the certainty-
# equivalence baseline (ce, command-filtered adaptive backstepping with the same model,
# regressors, error gains and command filter) and the oracle (the same backstepping
# with the run's true parameters), on the paper set and 1000 seeded random +-40 %
# cases of the paper's Section 4 scenario (200 s, estimates from zero), with every
# adaptation gain swept x{0.1, 1, 10} (adaptation_gain_factor: r_V, r_gamma, r_Q of
# ii; the Gamma of ce). The oracle adapts nothing, so it is flown once per case, not
# three times; each run's distance to it is measured on its oracle twin
# (oracle_distance). The ins_grade variants fly the same cases with the INS-grade sensor
# model (docs/realism.md; the same noise sequence in every run): I&I, CE and the oracle as
# shipped. The same controllers as a grid axis:
#   hsv campaign --cases nominal --grid controller=ii,ce,oracle --grid adaptation_gain_factor=0.1,1,10
#
#   hsv campaign --spec config/campaigns/ii-vs-ce.yaml --out runs/ii-vs-ce
cases: [nominal, plus40, minus40, thrust_low_drag_high, moment_low_lift_high, random0-999]
duration: 200
oracle_distance: true
variants:
  ii x0.1: {controller: ii, adaptation_gain_factor: 0.1}
  ii x1: {controller: ii, adaptation_gain_factor: 1.0}
  ii x10: {controller: ii, adaptation_gain_factor: 10.0}
  ce x0.1: {controller: ce, adaptation_gain_factor: 0.1}
  ce x1: {controller: ce, adaptation_gain_factor: 1.0}
  ce x10: {controller: ce, adaptation_gain_factor: 10.0}
  oracle: {controller: oracle}
  ii ins_grade: {controller: ii, sensor_profile: ins_grade}
  ce ins_grade: {controller: ce, sensor_profile: ins_grade}
  oracle ins_grade: {controller: oracle, sensor_profile: ins_grade}

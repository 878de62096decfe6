# A thousand seeded random ±40 % cases of the paper's Section 4 scenario (+100 m/s,
# +1000 m, estimates from zero, 200 s): the distribution behind the paper's claim.
#
#   hsv campaign --spec config/campaigns/paper-monte-carlo.yaml --out runs/monte-carlo
cases: [random0-999]
duration: 200

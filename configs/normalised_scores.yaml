# Normalised scores (the D4RL convention: 0 for a reference, 100 for an expert), so that tasks can
# be read side by side. Per task (an environment id on a scenario) two mean position errors:
#
#   score = 100 * (fixed_m - mean_error_m) / (fixed_m - reference_m)
#
# 0 is the fixed schedule's mean error on the task's 30 held-out seeds 100000-100029, 100 the
# best measured bound or planner at the heuristics' route discipline (named), on the same seeds.
# On the manoeuvre ids that is the clairvoyant bound held to the corridor rule
# (lookahead:horizon=5,corridor=1): the unbound bound flies less error (380.9 m on
# StarNavManoeuvre-v0, 367.3 m on StarNavJoint-v0) by spending 38.8 and 25.9 of 240 intervals
# outside the corridor, which is no reference for a task whose cost counts them; it scores above
# 100. On day-cruise-south no bound was flown; there 100 is the best planner,
# info-greedy:horizon=5. A score above 100 beats the reference; below 0, the fixed schedule.
# Every value is one measured row of the documentation's results pages (`source` says which);
# read by agents/evaluation/normalised.py (hale_env.config's strict reader: a key unknown, a task
# twice, a value not a finite positive number or a reference no better than the fixed schedule
# is an error naming it).
tasks:
  - env_id: hale_env/StarNav-v0
    scenario: day-cruise
    fixed_m: 900.2
    reference_policy: "lookahead:horizon=5"
    reference_m: 688.6
    source: "docs/results/starnav.md, the rows fixed and lookahead (StarNav-v0 flies no manoeuvres: the plain bound)"
  - env_id: hale_env/StarNavManoeuvre-v0
    scenario: day-cruise
    fixed_m: 922.2
    reference_policy: "lookahead:horizon=5,corridor=1"
    reference_m: 433.3
    source: "docs/results/manoeuvre.md, the rows fixed and lookahead (K = 5, corridor)"
  - env_id: hale_env/StarNavJoint-v0
    scenario: day-cruise
    fixed_m: 900.2
    reference_policy: "lookahead:horizon=5,corridor=1"
    reference_m: 391.1
    source: "docs/results/joint.md, the rows fixed and lookahead (K = 5, corridor)"
  - env_id: hale_env/StarNav-v0
    scenario: day-cruise-south
    fixed_m: 783.9
    reference_policy: "info-greedy:horizon=5"
    reference_m: 677.6
    source: "docs/results/held-out.md, StarNav-v0's table, the rows fixed and info-greedy (K = 5)"
  - env_id: hale_env/StarNavManoeuvre-v0
    scenario: day-cruise-south
    fixed_m: 828.9
    reference_policy: "info-greedy:horizon=5"
    reference_m: 533.7
    source: "docs/results/held-out.md, StarNavManoeuvre-v0's table, the rows fixed and info-greedy (K = 5)"
  - env_id: hale_env/StarNavJoint-v0
    scenario: day-cruise-south
    fixed_m: 783.9
    reference_policy: "info-greedy:horizon=5"
    reference_m: 518.1
    source: "docs/results/held-out.md, StarNavJoint-v0's table, the rows fixed and info-greedy (K = 5)"

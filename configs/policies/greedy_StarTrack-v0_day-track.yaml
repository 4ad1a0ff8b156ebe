# greedy on hale_env/StarTrack-v0 / day-track, written by hale-env tune: load it as greedy:config=PATH (this file), or greedy:config=greedy_StarTrack-v0_day-track from configs/policies/
policy: greedy
env_id: hale_env/StarTrack-v0
scenario: day-track
params:
  attitude_weight: 0.001960676808221299
  dwell: 1
  keep_margin: 0.1609953956783462
study:
  name: greedy_StarTrack-v0_day-track
  storage: sqlite:////work/runs/tune-greedy-daytrack/study.db
  sampler: cmaes
  trials: 40
  training_seeds:
  - 0
  - 15
  value: 0.7250405609715074
  value_ci95:
  - -0.06166912170246519
  - 1.9374194810102345
  incumbent:
    attitude_weight: 0.01
    dwell: 1
    keep_margin: 0.0
  held_out:
    seeds:
    - 100000
    - 100029
    return_difference:
      mean: -0.4601507083997679
      ci95:
      - -2.3551476184652227
      - 0.8971575934801687
      excludes_zero: false
    mean_position_error_difference_m:
      mean: 0.7840699391475037
      ci95:
      - -2.899427327916746
      - 5.246459891966022
      excludes_zero: false

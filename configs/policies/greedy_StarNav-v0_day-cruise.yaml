# greedy on hale_env/StarNav-v0 / day-cruise, written by hale-env tune: load it as greedy:config=PATH (this file), or greedy:config=greedy_StarNav-v0_day-cruise from configs/policies/
policy: greedy
env_id: hale_env/StarNav-v0
scenario: day-cruise
params:
  sun_weight: 0.20975313835599696
  moon_weight: 0.01186663276746458
  elevation_weight: -0.5406798639452512
  magnitude_weight: -1.6239769813470675
study:
  name: greedy_StarNav-v0_day-cruise
  storage: sqlite:////work/runs/tune-greedy-daycruise/study.db
  sampler: cmaes
  trials: 80
  training_seeds:
  - 0
  - 15
  value: 2.8204704002436696
  value_ci95:
  - -0.9635736971992513
  - 7.319070165738961
  incumbent:
    sun_weight: 0.0
    moon_weight: 0.0
    elevation_weight: 0.0
    magnitude_weight: 0.0
  held_out:
    seeds:
    - 100000
    - 100029
    return_difference:
      mean: -5.218193447422661
      ci95:
      - -15.03785399357591
      - 2.858019696979316
      excludes_zero: false
    mean_position_error_difference_m:
      mean: 17.718303079061577
      ci95:
      - -6.517443873037758
      - 47.52643646171866
      excludes_zero: false

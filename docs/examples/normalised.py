"""A mean position error as a normalised score: 0 the fixed schedule, 100 the task's named reference."""

from agents.evaluation.normalised import normalised_score, reference

ref = reference("hale_env/StarNav-v0", "day-cruise")
print(f"0 = fixed {ref.zero_m} m, 100 = {ref.hundred_policy} {ref.hundred_m} m")
print(f"greedy's 726.8 m scores {normalised_score('hale_env/StarNav-v0', 'day-cruise', 726.8):.1f}")
print("a task without a reference pair:", normalised_score("hale_env/StarNav-v0", "paper-night", 500.0))

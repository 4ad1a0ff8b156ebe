"""The native vector environment, and saving and restoring an environment's state bit for bit."""

import gymnasium
import numpy as np

import hale_env  # noqa: F401

# N flights in one numba call; env i flies what a single env reset with seed s + i flies
vec = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=4, vectorization_mode="vector_entry_point",
                         scenario="day-cruise", episode_s=600.0)
obs, infos = vec.reset(seed=0)
masks = vec.unwrapped.action_masks()  # shape (4, 6): one mask per flight
actions = np.array([int(np.flatnonzero(m)[0]) for m in masks])
obs, rewards, terminated, truncated, infos = vec.step(actions)
print(obs.shape, rewards.shape)
vec.close()

# get_state() is small and picklable; set_state() continues bit for bit
env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", episode_s=600.0)
env.reset(seed=1)
env.step(3)
state = env.unwrapped.get_state()
first = [env.step(k % 6)[1] for k in range(3)]
env.unwrapped.set_state(state)
again = [env.step(k % 6)[1] for k in range(3)]
assert first == again, (first, again)
print("the same rewards after set_state:", first)

"""The Gymnasium environments (docs/architecture.md), registered when :mod:`hale_env` is imported.

Gymnasium 1.x has no plugin entry points, so ``import hale_env`` registers the ids and
``gymnasium.make("hale_env:hale_env/StarNav-v0")`` works in a fresh process (Gymnasium imports
the module named before the colon first).
"""

from gymnasium.envs.registration import register, registry

ENV_IDS = {
    "hale_env/StarNav-v0": "hale_env.envs.star_nav:StarNavSensorsEnv",
    "hale_env/StarNavManoeuvre-v0": "hale_env.envs.star_nav:StarNavManoeuvreEnv",
    "hale_env/StarNavJoint-v0": "hale_env.envs.star_nav:StarNavJointEnv",
    "hale_env/StarTrack-v0": "hale_env.envs.star_track:StarTrackEnv",
}
# the StarNav ids (the wide-field sensors and the manoeuvres: the scenarios without trackers);
# hale_env/StarTrack-v0 flies the tracker scenarios (day-track, night-track)
NAV_IDS = tuple(i for i in ENV_IDS if i != "hale_env/StarTrack-v0")
# the native vector environment of each id (gymnasium.make_vec(..., vectorization_mode="vector_entry_point"))
VECTOR_ENTRY_POINTS = {
    "hale_env/StarNav-v0": "hale_env.envs.vector:make_sensors_vec",
    "hale_env/StarNavManoeuvre-v0": "hale_env.envs.vector:make_manoeuvre_vec",
    "hale_env/StarNavJoint-v0": "hale_env.envs.vector:make_joint_vec",
    "hale_env/StarTrack-v0": "hale_env.envs.vector:make_track_vec",
}


def register_envs() -> None:
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, vector_entry_point=VECTOR_ENTRY_POINTS[env_id],
                     disable_env_checker=False)


register_envs()

__all__ = ["ENV_IDS", "NAV_IDS", "VECTOR_ENTRY_POINTS", "register_envs"]

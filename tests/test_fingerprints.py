"""Every environment behaves as its committed fingerprint says, unless its version says otherwise.

Gymnasium's convention: an environment whose results change gets a new version. A fingerprint
(tests/fingerprints.py) hashes what a user sees of a few episodes (observations, rewards, ends,
infos) per id and scenario, of the native vector environment in both autoreset modes, and of
the flight's records alone. A change of behaviour fails here until the id is bumped to a new
version, its "Version History" says what changed, and ``python tests/fingerprints.py record``
writes the new fingerprints.
"""

import json
import re

import gymnasium
import pytest

from fingerprints import (FLIGHT_CASES, PATH, episode_fingerprint, flight_fingerprint, reward_difference, scenarios,
                          vector_fingerprint)
from hale_env.envs import ENV_IDS

COMMITTED = json.loads(PATH.read_text())
HOW = ("if the change is meant, bump the id's version, say what changed in its class docstring's "
       "Version History, and re-record: python tests/fingerprints.py record")


def test_the_committed_fingerprints_cover_every_registered_id_and_scenario():
    for group in ("envs", "vector"):
        assert sorted(COMMITTED[group]) == sorted(ENV_IDS), (
            f"fingerprints.json's {group} ids {sorted(COMMITTED[group])} are not the registered ids {sorted(ENV_IDS)}: "
            "an id renamed or bumped needs its fingerprints recorded")
    for env_id in ENV_IDS:
        assert sorted(COMMITTED["envs"][env_id]) == scenarios(env_id), f"{env_id}: a scenario has no fingerprint"
    assert sorted(COMMITTED["flight"]) == sorted(f"{m}/{i}" for m, i in FLIGHT_CASES)


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_every_id_version_is_in_its_version_history(env_id):
    version = re.fullmatch(r".*-v(\d+)", env_id).group(1)
    doc = gymnasium.spec(env_id).entry_point
    module, name = doc.split(":")
    cls = getattr(__import__(module, fromlist=[name]), name)
    # the id's own class, or the base class whose manual it shares
    docs = [c.__doc__ for c in cls.__mro__ if c.__doc__ and "Version History" in c.__doc__]
    assert docs, f"{env_id}: neither its class nor a base class has a Version History section"
    history = docs[0].split("Version History", 1)
    assert re.search(rf"\bv{version}\b", history[1]), f"{env_id}: its Version History does not name v{version}"


@pytest.mark.parametrize("env_id, scenario", [(e, s) for e in sorted(ENV_IDS) for s in scenarios(e)])
def test_an_environment_flies_as_its_fingerprint_says(env_id, scenario):
    old = COMMITTED["envs"][env_id][scenario]
    new = episode_fingerprint(env_id, scenario)
    assert new["sha256"] == old["sha256"], f"{env_id} on {scenario} changed: {reward_difference(old, new)}; {HOW}"


@pytest.mark.parametrize("env_id, mode", [(e, m) for e in sorted(ENV_IDS) for m in ("next_step", "same_step")])
def test_the_native_vector_environment_flies_as_its_fingerprint_says(env_id, mode):
    old = COMMITTED["vector"][env_id][mode]
    new = vector_fingerprint(env_id, mode)
    assert new["sha256"] == old["sha256"], f"{env_id}'s vector env ({mode} autoreset) changed: {reward_difference(old, new)}; {HOW}"


@pytest.mark.parametrize("mode, imu", FLIGHT_CASES)
def test_a_flight_records_what_its_fingerprint_says(mode, imu):
    old = COMMITTED["flight"][f"{mode}/{imu}"]
    new = flight_fingerprint(mode, imu)
    assert new["sha256"] == old["sha256"], (
        f"the {mode} flight with the {imu} IMU changed (its horizontal error: {reward_difference(old, new)}); "
        "every id flies it: bump the ids' versions and re-record with python tests/fingerprints.py record")

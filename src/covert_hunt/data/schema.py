"""The offline dataset file: one HDF5 file, readable with h5py alone (``docs/datasets.md``).

Writing goes to ``NAME.PID.partial`` and is renamed when complete, so an interrupted collection
never leaves a file that looks finished. Opening checks the schema and environment versions
and a SHA-256 checksum over every array, and fails with one line naming the problem.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from covert_hunt import __version__
from covert_hunt.config import EnvConfig
from covert_hunt.files import atomic_path, deferred_interrupt
from covert_hunt.world.core import ENV_ID, ENV_VERSION

SCHEMA_VERSION = 2
"""2: positions in metres (``positions``, ``next_positions``) and the ``roles`` attribute"""

#: The per-vehicle block of ``states`` (HuntWorld.global_state): M hunters then the target, 7 values
#: each, then 3 per obstacle. Normalised like the observations (eq. 14): velocity by the vehicle's
#: speed limit, position by the arena (2 x / size - 1), time by the horizon.
STATE_LAYOUT = ("velocity_x / v_max", "velocity_y / v_max", "cos heading", "sin heading",
                "x (normalised)", "y (normalised)", "t / max_steps")
OBSTACLE_LAYOUT = ("x (normalised)", "y (normalised)", "radius / arena size")

#: Per-transition arrays (leading axis N = transitions): name -> description.
TRANSITION_FIELDS = {
    "observations": "(N, M, obs_dim) float32 hunters' observations o_t (eq. 14 layout)",
    "next_observations": "(N, M, obs_dim) float32 o_{t+1}",
    "states": "(N, state_dim) float32 global state s_t (HuntWorld.global_state; STATE_LAYOUT per vehicle, "
              "hunters then target, then OBSTACLE_LAYOUT per obstacle)",
    "next_states": "(N, state_dim) float32 s_{t+1}",
    "positions": "(N, M+1, 2) float64 every vehicle's position [m] at s_t, hunters then the target",
    "next_positions": "(N, M+1, 2) float64 positions [m] at s_{t+1} (D of the step is computed from these)",
    "target_observations": "(N, target_obs_dim) float32 the target's observation",
    "actions": "(N, M, 2) float32 normalised actions in [-1, 1]",
    "actions_physical": "(N, M, 2) float32 (heading theta [rad], speed v [m/s]) of eq. 15",
    "rewards": "(N, M) float32 hunters' rewards (eq. 19, shared)",
    "terminations": "(N,) bool captured at this step",
    "truncations": "(N,) bool horizon reached at this step",
    "kl": "(N,) float32 per-step D (sum over transmitters)",
    "covert_ok": "(N,) bool D <= 2 eps^2",
    "detected": "(N,) bool the target detected a transmission",
    "captured": "(N,) bool success at this step",
    "collisions": "(N, M) bool hunter contacts at this step",
    "episode_ids": "(N,) int32 episode index of each transition",
    "timesteps": "(N,) int32 decision index t within the episode",
}
#: Per-episode arrays in group ``episodes`` (leading axis E).
EPISODE_FIELDS = {
    "starts": "(E,) int64 index of the episode's first transition",
    "lengths": "(E,) int64 transitions in the episode",
    "policy": "(E,) int32 index into the 'policies' attribute",
    "success": "(E,) bool captured before the horizon",
    "returns": "(E,) float32 undiscounted hunter return",
}


class DatasetError(ValueError):
    """A dataset file is missing, incomplete, corrupt or of another version."""


@dataclass
class Dataset:
    """A dataset held in memory: ``arrays`` (transitions), ``episodes`` and ``attrs``."""

    arrays: dict[str, np.ndarray]
    episodes: dict[str, np.ndarray]
    attrs: dict
    path: Path | None = None

    @property
    def config(self) -> EnvConfig:
        return EnvConfig.from_stored(json.loads(self.attrs["config"]))

    @property
    def num_transitions(self) -> int:
        return int(self.arrays["actions"].shape[0])

    @property
    def num_episodes(self) -> int:
        return int(self.episodes["starts"].shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]


def _checksum(arrays: dict[str, np.ndarray], episodes: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for group in (arrays, episodes):
        for name in sorted(group):
            a = np.ascontiguousarray(group[name])
            h.update(name.encode())
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
    return h.hexdigest()


#: Attributes that change what a dataset means (the world it was made in, who made it, how its
#: episodes were seeded); each is hashed on writing and checked on every read.
MEANING_ATTRS = ("config", "tier", "policies", "policy_episodes", "roles", "seed", "seed_scheme", "target_policy")


def _stored(value) -> str:
    """An attribute as HDF5 holds it, as text (dicts and lists are stored as JSON)."""
    if isinstance(value, (dict, list)):
        value = json.dumps(value)
    if isinstance(value, bytes):
        value = value.decode()
    return str(value)


def _attr_hashes(attrs: dict) -> dict:
    return {k: hashlib.sha256(_stored(attrs[k]).encode()).hexdigest()[:16] for k in MEANING_ATTRS if k in attrs}


def _check_attrs(path: Path, attrs: dict) -> None:
    """DatasetError naming the first attribute that no longer is what was written."""
    try:
        json.loads(attrs.get("config", "{}"))
    except (TypeError, ValueError):
        raise DatasetError(f"dataset '{path}': its 'config' attribute is not JSON (the file was edited or "
                           "damaged); collect it again") from None
    if "attr_checksums" not in attrs:  # written before attributes were hashed
        return
    written, now = json.loads(attrs["attr_checksums"]), _attr_hashes(attrs)
    for key in sorted(set(written) | set(now)):
        if written.get(key) != now.get(key):
            raise DatasetError(f"dataset '{path}': its '{key}' attribute was changed after it was written (it no "
                               "longer matches its checksum); collect it again or restore the file")


def write_dataset(path: str | Path, arrays: dict, episodes: dict, attrs: dict,
                  normalisers: dict | None = None, overwrite: bool = False) -> Path:
    """Write atomically (temporary name, then rename). Refuses to replace a file unless told."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise DatasetError(f"'{path}' exists; pass --overwrite to replace it or choose another --out")
    missing = [k for k in TRANSITION_FIELDS if k not in arrays]
    missing += [k for k in EPISODE_FIELDS if k not in episodes]
    if missing:
        raise DatasetError(f"dataset is missing fields {missing}")
    path.parent.mkdir(parents=True, exist_ok=True)
    n = int(arrays["actions"].shape[0])
    chunk = max(1, min(n, 4096))
    # an interrupt is raised after the file is closed, so the temporary file is removed, never kept
    with atomic_path(path) as tmp, deferred_interrupt(), h5py.File(tmp, "w") as f:
        for name, value in arrays.items():
            value = np.asarray(value)
            f.create_dataset(name, data=value, chunks=(chunk,) + value.shape[1:] if n else None,
                             compression="gzip", compression_opts=4, shuffle=True)
        g = f.create_group("episodes")
        for name, value in episodes.items():
            g.create_dataset(name, data=np.asarray(value))
        if normalisers:
            ng = f.create_group("normalisers")
            for name, stats in normalisers.items():
                sub = ng.create_group(name)
                for k, v in stats.items():
                    sub.create_dataset(k, data=np.asarray(v))
        meta = {"schema_version": SCHEMA_VERSION, "env_id": ENV_ID, "env_version": ENV_VERSION,
                "package_version": __version__, "num_transitions": n,
                "num_episodes": int(np.asarray(episodes["starts"]).shape[0]),
                "checksum": _checksum({k: np.asarray(v) for k, v in arrays.items()},
                                      {k: np.asarray(v) for k, v in episodes.items()}),
                "attr_checksums": json.dumps(_attr_hashes(attrs))}
        for k, v in {**attrs, **meta}.items():
            f.attrs[k] = v if not isinstance(v, (dict, list)) else json.dumps(v)
    return path


def _opened(path: Path) -> Path:
    if path.is_dir():
        raise DatasetError(f"dataset '{path}' is a folder; pass the .h5 file written by `covert-hunt collect`")
    if not path.is_file():
        partial = any(path.parent.glob(f"{path.name}*.partial")) if path.parent.is_dir() else False
        hint = " (an unfinished collection left a .partial file; collect again)" if partial else ""
        raise DatasetError(f"dataset '{path}' not found{hint}")
    return path


def _versioned_attrs(f: h5py.File, path: Path) -> dict:
    """The file's attributes, refused in one line when its schema or environment is not this version's."""
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    schema = attrs.get("schema_version")
    if schema != SCHEMA_VERSION:
        raise DatasetError(f"dataset '{path}' has schema version {schema}, this covert-hunt reads "
                           f"{SCHEMA_VERSION}; collect it again with this version")
    if attrs.get("env_id") != ENV_ID:
        raise DatasetError(f"dataset '{path}' was made on {attrs.get('env_id')}, this package "
                           f"simulates {ENV_ID}; collect it again")
    return attrs


def read_attrs(path: str | Path) -> dict:
    """A dataset's attributes alone (its config, seeding, behaviour policies), without its arrays."""
    path = _opened(Path(path))
    try:
        with h5py.File(path, "r") as f:
            return _versioned_attrs(f, path)
    except DatasetError:
        raise
    except OSError as exc:
        raise DatasetError(f"dataset '{path}' is truncated or corrupt ({str(exc).splitlines()[0]}); "
                           "collect it again") from None


def read_dataset(path: str | Path, verify: bool = True) -> Dataset:
    """Load a dataset into memory, checking versions and (by default) the checksum."""
    path = _opened(Path(path))
    try:
        with h5py.File(path, "r") as f:
            attrs = _versioned_attrs(f, path)
            arrays = {k: f[k][()] for k in TRANSITION_FIELDS}
            episodes = {k: f["episodes"][k][()] for k in EPISODE_FIELDS}
            normalisers = {name: {k: g[k][()] for k in g} for name, g in f["normalisers"].items()} \
                if "normalisers" in f else {}
    except DatasetError:
        raise
    except (OSError, KeyError) as exc:
        raise DatasetError(f"dataset '{path}' is truncated or corrupt ({str(exc).splitlines()[0]}); "
                           "collect it again") from None
    if verify and _checksum(arrays, episodes) != attrs.get("checksum"):
        raise DatasetError(f"dataset '{path}' fails its checksum: the file was modified or damaged; "
                           "collect it again")
    if verify:
        _check_attrs(path, attrs)
    attrs["normalisers"] = normalisers
    return Dataset(arrays, episodes, attrs, path)

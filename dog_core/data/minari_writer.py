"""Write episodes as a Minari dataset, all or nothing: the id checked before any work, the folder
removed on any failure or Ctrl-C, a disk error as one line."""

from __future__ import annotations

import os
import shutil
import warnings

import numpy as np

from dog_core.errors import DogError


def check_dataset_id_free(dataset_id: str) -> None:
    """Fail early, before generating, if the id is malformed, taken, or its root unwritable."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage.datasets_root_dir import get_dataset_path

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # minari 0.5 raises TypeError for an id without its -vN
        raise DogError(f"malformed dataset id {dataset_id!r}: ids look like namespace/name-v0") from None
    root = os.environ.get("MINARI_DATASETS_PATH") or os.path.join(os.path.expanduser("~"), ".minari", "datasets")
    try:
        path = get_dataset_path(dataset_id)
    except OSError as e:
        raise DogError(f"cannot create the Minari root {root}: {e.strerror}") from None
    if path.exists():
        raise DogError(
            f"dataset {dataset_id!r} already exists at {path}; pick another --dataset-id or delete it "
            f"(minari delete {dataset_id})"
        )
    probe = path.parent
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK):
        raise DogError(f"cannot write dataset {dataset_id!r}: {probe} is not writable")


def write_minari_dataset(
    dataset_id: str,
    env_id: str,
    episodes: list[tuple[np.ndarray, np.ndarray]],
    description: str,
    algorithm_name: str,
    code_permalink: str,
) -> None:
    """Write goal-free episodes (no rewards) of the registered env `env_id` as a Minari dataset;
    on any failure or Ctrl-C, remove what was written."""
    import gymnasium as gym
    from minari.data_collector import EpisodeBuffer

    check_dataset_id_free(dataset_id)
    buffers = []
    for k, (obs, act) in enumerate(episodes):
        t = len(act)
        trunc = np.zeros(t, dtype=bool)
        trunc[-1] = True
        buffers.append(
            EpisodeBuffer(
                id=k,
                observations=obs,
                actions=act,
                rewards=np.zeros(t, dtype=np.float64),
                terminations=np.zeros(t, dtype=bool),
                truncations=trunc,
            )
        )
    env = gym.make(env_id)
    create_dataset_or_nothing(
        dataset_id,
        buffers,
        env=env,
        eval_env=env.spec,
        algorithm_name=algorithm_name,
        code_permalink=code_permalink,
        description=description,
    )


def create_dataset_or_nothing(dataset_id: str, buffers: list, **minari_kwargs) -> None:
    """`minari.create_dataset_from_buffers`, with the project as author; on any failure or Ctrl-C
    the half-written dataset is removed, and a disk error becomes a one-line DogError."""
    import minari
    from minari.storage.datasets_root_dir import get_dataset_path

    path = get_dataset_path(dataset_id)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*author_email.*", category=UserWarning)
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id, buffer=buffers, author="DOG Playground", **minari_kwargs
            )
    except BaseException as e:
        shutil.rmtree(path, ignore_errors=True)
        if isinstance(e, OSError):
            raise DogError(f"could not write dataset {dataset_id!r} at {path}: {e}") from None
        raise

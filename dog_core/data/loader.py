"""Load any Minari dataset as a list of episodes of flat state vectors.

Our own datasets store flat (x, y, vx, vy) observations. The official D4RL pointmaze ports
(`D4RL/pointmaze/*`, Gymnasium-Robotics' PointMaze) store dict observations
{observation, achieved_goal, desired_goal} in another frame: the maze centred on the origin and
its rows running along -y. `pointmaze_to_dog_frame` maps those into this project's frame, where
cell (row i, column j) is centred at (x, y) = (i, j), so the same planner and goals apply.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from dog_core.errors import DogError


@dataclass
class OfflineDataset:
    """Episodes of states and actions: `observations[k]` is [T_k + 1, D], `actions[k]` is [T_k, A]."""

    dataset_id: str
    observations: list[np.ndarray]
    actions: list[np.ndarray]
    returns: np.ndarray | None = None
    """[num_episodes] each episode's summed reward, where the dataset records rewards."""

    @property
    def num_episodes(self) -> int:
        return len(self.observations)

    @property
    def num_steps(self) -> int:
        return int(sum(len(a) for a in self.actions))

    @property
    def state_dim(self) -> int:
        return int(self.observations[0].shape[1])


def pointmaze_to_dog_frame(states: np.ndarray, maze_map: list[list]) -> np.ndarray:
    """Map Gymnasium-Robotics PointMaze states (x, y, vx, vy) into this project's frame.

    There, cell (i, j) of an R x C map (scale 1) is centred at (j + 0.5 - C/2, R/2 - i - 0.5);
    here at (i, j). So x_dog = R/2 - 0.5 - y, y_dog = x + C/2 - 0.5, and the velocities rotate
    the same way.
    """
    rows, cols = len(maze_map), len(maze_map[0])
    s = np.asarray(states, dtype=np.float32)
    out = np.empty_like(s)
    out[:, 0] = rows / 2 - 0.5 - s[:, 1]
    out[:, 1] = s[:, 0] + cols / 2 - 0.5
    out[:, 2] = -s[:, 3]
    out[:, 3] = s[:, 2]
    return out


def load_offline_dataset(dataset_id: str, make_command: str | None = None) -> OfflineDataset:
    """Read a local Minari dataset into flat episodes; dict observations are converted.
    `make_command`: the command a "not found" error tells the user to run (the registry's
    `generate_command` knows which world makes which id)."""
    import minari

    try:
        dataset = minari.load_dataset(dataset_id)
    except FileNotFoundError:
        from minari.storage.datasets_root_dir import get_dataset_path

        raise DogError(
            f"dataset {dataset_id!r} not found in the Minari root ({get_dataset_path()}); make it with "
            f"`{make_command or f'python -m dog_core generate --scene SCENE --dataset-id {dataset_id}'}` or set "
            "MINARI_DATASETS_PATH"
        ) from None
    except Exception as e:  # corrupt metadata or hdf5
        raise DogError(f"dataset {dataset_id!r} could not be read: {e}") from None
    maze_map = _pointmaze_map(dataset)
    observations, actions, returns = [], [], []
    for episode in dataset.iterate_episodes():
        obs = episode.observations
        if isinstance(obs, dict):
            if "observation" not in obs:
                raise DogError(
                    f"dataset {dataset_id!r} has dict observations without an 'observation' key "
                    f"(keys: {', '.join(obs)})"
                )
            obs = obs["observation"]
            if maze_map is not None:
                obs = pointmaze_to_dog_frame(obs, maze_map)
        obs = np.asarray(obs, dtype=np.float32)
        act = np.asarray(episode.actions, dtype=np.float32)
        if obs.ndim != 2 or len(obs) != len(act) + 1:
            raise DogError(
                f"dataset {dataset_id!r} episode {episode.id}: {len(obs)} observations for {len(act)} actions"
            )
        observations.append(obs)
        actions.append(act)
        rewards = getattr(episode, "rewards", None)
        returns.append(float(np.sum(rewards)) if rewards is not None and len(rewards) == len(act) else np.nan)
    if not observations:
        raise DogError(f"dataset {dataset_id!r} has no episodes")
    ret = np.array(returns) if np.isfinite(returns).all() else None
    return OfflineDataset(dataset_id=dataset_id, observations=observations, actions=actions, returns=ret)


def union_of(datasets: list[OfflineDataset]) -> OfflineDataset:
    """One dataset holding every episode of `datasets` (their ids joined by '+'), for training on
    a mixture such as medium + expert without writing it to disk."""
    if not datasets:
        raise DogError("no dataset ids given")
    if len(datasets) == 1:
        return datasets[0]
    dims = {d.state_dim for d in datasets}
    if len(dims) != 1:
        raise DogError(
            f"datasets {', '.join(d.dataset_id for d in datasets)} have different state sizes {sorted(dims)}"
        )
    returns = None if any(d.returns is None for d in datasets) else np.concatenate([d.returns for d in datasets])
    return OfflineDataset(
        dataset_id="+".join(d.dataset_id for d in datasets),
        observations=[o for d in datasets for o in d.observations],
        actions=[a for d in datasets for a in d.actions],
        returns=returns,
    )


def _pointmaze_map(dataset) -> list[list] | None:
    """The maze map of a Gymnasium-Robotics PointMaze dataset, or None for other datasets."""
    spec = dataset.storage.metadata.get("env_spec")
    if spec is None:
        return None
    if isinstance(spec, str):
        try:
            spec = json.loads(spec)
        except json.JSONDecodeError:
            return None
    if not isinstance(spec, dict) or "PointMaze" not in str(spec.get("id", "")):
        return None
    maze_map = (spec.get("kwargs") or {}).get("maze_map")
    if not maze_map:
        raise DogError(f"PointMaze dataset {dataset.spec.dataset_id!r} does not record its maze_map")
    return maze_map

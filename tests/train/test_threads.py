"""The threads of a training run (``train.callbacks.set_threads``, ``PhaseThreads``): by default
PPO's rollouts run torch on one thread beside the env kernels and its updates run torch on the
process's cores, whatever the load (so that a seed trains the same policy); fixed counts stay
fixed; off-policy updates stay on one thread."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")

import numba  # noqa: E402
import stable_baselines3 as sb3  # noqa: E402
import torch  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from quad_env import threads as qt  # noqa: E402
from tests.train import toy  # noqa: E402
from train.callbacks import PhaseThreads, set_threads  # noqa: E402
from train.config import build_config  # noqa: E402
from train.run import train  # noqa: E402


class Seen(BaseCallback):
    """Records torch's and numba's thread counts at every rollout step."""

    def __init__(self, seen: dict):
        super().__init__()
        self.seen = seen

    def _on_step(self) -> bool:
        self.seen["rollout"].add(torch.get_num_threads())
        self.seen["rollout_numba"].add(numba.get_num_threads())
        return True


@pytest.fixture
def two_cores(monkeypatch):
    """A process allowed two cores, with the threads restored afterwards."""
    torch_before, numba_before = torch.get_num_threads(), numba.get_num_threads()
    monkeypatch.setattr(qt, "max_threads", lambda: 2)
    yield monkeypatch
    torch.set_num_threads(torch_before)
    numba.set_num_threads(numba_before)


def _train_toy(tmp_path, toy_cfg, algo_cls, monkeypatch, **overrides) -> dict:
    seen = {"rollout": set(), "rollout_numba": set(), "update": set()}
    original = algo_cls.train

    def recording_train(self, *a, **k):
        seen["update"].add(torch.get_num_threads())
        return original(self, *a, **k)

    monkeypatch.setattr(algo_cls, "train", recording_train)
    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, config_file=str(toy_cfg),
                       overrides={"out": str(tmp_path / "run"), "eval_freq": 0, "progress_bar": False,
                                  "verbose": 0, "checkpoint_freq": 10_000, "timesteps": 768,
                                  **overrides})
    summary = train(cfg, callbacks=[Seen(seen)])
    seen["summary"] = summary
    return seen


@pytest.mark.parametrize("free", [2, 1])
def test_by_default_ppo_updates_take_the_cores_and_rollouts_one_torch_thread(
        tmp_path, toy_cfg, two_cores, free):
    # a busy neighbour (one free core) does not change the update's count: the count sets
    # torch's summation order, and with it the trained policy
    two_cores.setattr(qt, "free_cores", lambda max_age=0.2: free)
    seen = _train_toy(tmp_path, toy_cfg, sb3.PPO, two_cores)
    assert seen["rollout"] == {1}
    assert seen["rollout_numba"] == {min(2, numba.config.NUMBA_NUM_THREADS)}
    assert seen["update"] == {2}
    assert seen["summary"]["threads"] == (
        f"rollouts: torch 1 thread, env kernels {min(2, numba.config.NUMBA_NUM_THREADS)}; "
        "updates: torch 2 threads")


def test_the_same_seed_trains_the_same_policy_with_the_default_threads(tmp_path, toy_cfg,
                                                                        two_cores):
    params = []
    for k in range(2):
        _train_toy(tmp_path / str(k), toy_cfg, sb3.PPO, two_cores)
        model = sb3.PPO.load(tmp_path / str(k) / "run" / "model.zip", device="cpu")
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    assert torch.equal(params[0], params[1])


def test_fixed_thread_counts_hold_in_both_phases(tmp_path, toy_cfg, two_cores):
    two_cores.setattr(qt, "free_cores", lambda max_age=0.2: 1)
    seen = _train_toy(tmp_path, toy_cfg, sb3.PPO, two_cores, threads=2, numba_threads=1)
    assert seen["rollout"] == {2} and seen["update"] == {2}
    assert seen["rollout_numba"] == {1}
    assert seen["summary"]["threads"] == "torch 2 thread(s), env kernels 1"


def test_off_policy_runs_keep_torch_on_one_thread(two_cores):
    callbacks, note = set_threads(0, 0, on_policy=False)
    assert callbacks == [] and torch.get_num_threads() == 1
    assert note.startswith("torch 1 thread")


def test_the_phases_switch_torch_between_one_thread_and_the_cores(two_cores):
    cb = PhaseThreads(cores=2)
    cb._on_rollout_end()
    assert torch.get_num_threads() == 2
    cb._on_rollout_start()
    assert torch.get_num_threads() == 1


@pytest.mark.parametrize("torch_threads, numba_threads", [(-1, 0), (0, -2)])
def test_negative_thread_counts_are_refused(torch_threads, numba_threads):
    with pytest.raises(ValueError, match="threads must be >= 0"):
        set_threads(torch_threads, numba_threads, on_policy=True)
    with pytest.raises(ValueError, match="cores"):
        PhaseThreads(cores=0)

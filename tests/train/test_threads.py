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
from train.run import is_on_policy, train  # noqa: E402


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
        "updates: torch 2 thread(s)")


def test_the_same_seed_trains_the_same_policy_whatever_the_load(tmp_path, toy_cfg, two_cores):
    params, updates = [], []
    for k, free in enumerate((2, 1)):
        two_cores.setattr(qt, "free_cores", lambda max_age=0.2, f=free: f)
        seen = _train_toy(tmp_path / str(k), toy_cfg, sb3.PPO, two_cores)
        updates.append(seen["update"])
        model = sb3.PPO.load(tmp_path / str(k) / "run" / "model.zip", device="cpu")
        params.append(torch.cat([p.detach().flatten() for p in model.policy.parameters()]))
    assert updates[0] == updates[1] == {2}
    assert torch.equal(params[0], params[1])


def test_a_resumed_run_keeps_the_update_threads_of_its_first_session(tmp_path, toy_cfg, two_cores):
    from train.run import read_config

    _train_toy(tmp_path, toy_cfg, sb3.PPO, two_cores)
    cfg = read_config(tmp_path / "run")
    assert cfg.threads == 0 and cfg.update_threads == 2
    two_cores.setattr(qt, "max_threads", lambda: 1)  # resumed where the process has one core
    cfg.timesteps = 1280
    seen = {"update": set()}
    original = sb3.PPO.train

    def recording_train(self, *a, **k):
        seen["update"].add(torch.get_num_threads())
        return original(self, *a, **k)

    two_cores.setattr(sb3.PPO, "train", recording_train)
    train(cfg, resume=True)
    assert seen["update"] == {2}


def test_train_gives_the_caller_its_threads_back(tmp_path, toy_cfg, two_cores):
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    _train_toy(tmp_path, toy_cfg, sb3.PPO, two_cores)
    assert torch.get_num_threads() == 1 and numba.get_num_threads() == 1


def test_only_on_policy_algorithms_have_a_rollout_and_an_update_phase():
    """The one test of the split that the training command, its argument check and a sweep
    trial's equivalent command all ask."""
    assert is_on_policy("ppo") and is_on_policy("PPO") and not is_on_policy("sac")
    with pytest.raises(ValueError, match="unknown algorithm 'td3'"):
        is_on_policy("td3")


def test_sac_updates_stay_on_one_torch_thread(tmp_path, two_cores):
    toy.register()
    cfgf = tmp_path / "sac.yml"
    cfgf.write_text(toy.TOY_SAC_CONFIG)
    seen = []
    original = sb3.SAC.train

    def recording_train(self, *a, **k):
        seen.append(torch.get_num_threads())
        return original(self, *a, **k)

    two_cores.setattr(sb3.SAC, "train", recording_train)
    cfg = build_config(algo="sac", env_id=toy.TOY_ID, config_file=str(cfgf),
                       overrides={"out": str(tmp_path / "sac"), "eval_freq": 0, "progress_bar": False,
                                  "verbose": 0, "checkpoint_freq": 10_000, "timesteps": 200})
    s = train(cfg)
    assert seen and set(seen) == {1}
    assert s["threads"] == f"torch 1 thread, env kernels {min(2, numba.config.NUMBA_NUM_THREADS)}"


@pytest.mark.parametrize("flag, value", [("--threads", "0"), ("--numba-threads", "0")])
def test_the_command_line_takes_zero_for_chosen_per_phase(tmp_path, toy_cfg, flag, value):
    from train.__main__ import build_parser, resolve

    args = build_parser().parse_args(["--algo", "ppo", "--env", toy.TOY_ID, "--config", str(toy_cfg),
                                      "--out", str(tmp_path / "r"), flag, value])
    cfg = resolve(args)
    assert cfg.threads == 0 and cfg.numba_threads == 0


def test_the_command_line_fixes_the_updates_thread_count(tmp_path, toy_cfg, capsys):
    from train.__main__ import build_parser, resolve

    args = build_parser().parse_args(["--algo", "ppo", "--env", toy.TOY_ID, "--config", str(toy_cfg),
                                      "--out", str(tmp_path / "r"), "--threads", "0",
                                      "--update-threads", "2"])
    cfg = resolve(args)
    assert (cfg.threads, cfg.update_threads) == (0, 2)
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--update-threads", "-1"])
    assert e.value.code == 2
    assert "--update-threads" in capsys.readouterr().err
    # nothing for it to set: fixed threads, or an off-policy algorithm
    sac_cfg = tmp_path / "sac.yml"
    sac_cfg.write_text(toy.TOY_SAC_CONFIG)
    for argv, says in ((["--algo", "ppo", "--config", str(toy_cfg), "--threads", "2"], "--threads 2"),
                       (["--algo", "sac", "--config", str(sac_cfg)], "sac has no separate update")):
        args = build_parser().parse_args(argv + ["--env", toy.TOY_ID, "--out", str(tmp_path / "x"),
                                                 "--update-threads", "2"])
        with pytest.raises(SystemExit) as e:
            resolve(args)
        assert e.value.code == 2
        assert says in capsys.readouterr().err


def test_a_negative_thread_count_in_a_run_folder_is_one_line_error(tmp_path, toy_cfg, capsys):
    import yaml

    from train.__main__ import main

    run = tmp_path / "r"
    assert main(["--algo", "ppo", "--env", toy.TOY_ID, "--config", str(toy_cfg), "--out", str(run),
                 "--timesteps", "256", "--n-envs", "2", "--no-progress", "--verbose", "0",
                 "--eval-freq", "0"]) == 0
    cfg = yaml.safe_load((run / "config.yml").read_text())
    cfg["numba_threads"] = -1
    (run / "config.yml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(SystemExit) as e:
        main(["--out", str(run), "--resume", "--timesteps", "512", "--no-progress"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "python -m train: error: numba_threads must be an integer >= 0 (0: chosen per phase), got -1"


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

"""Run folders are safe to use: one writer at a time (``train.lock``), resume survives damaged
checkpoints (manifests), and every bad command-line argument is one line on stderr with exit
status 2 and no folder left behind."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from tests.train import toy  # noqa: E402
from train.checkpoint import find_checkpoint  # noqa: E402
from train.config import build_config  # noqa: E402
from train.run import read_config, train  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _cli_script(argv: list[str]) -> str:
    return textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        from tests.train import toy
        toy.register()
        from train.__main__ import main
        sys.exit(main({argv!r}))
    """)


def _toy_argv(toy_cfg, out, *extra) -> list[str]:
    return ["--algo", "ppo", "--env", toy.TOY_ID, "--config", str(toy_cfg), "--out", str(out),
            "--eval-freq", "0", "--no-progress", "--verbose", "0", *extra]


# ---- one writer per run folder ------------------------------------------------------------------
def test_second_writer_fails_at_once_and_stale_lock_is_taken_over(tmp_path, toy_cfg, capsys):
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-c", _cli_script(_toy_argv(
        toy_cfg, out, "--seed", "1", "--timesteps", "100000000", "--checkpoint-freq", "256"))],
        cwd=str(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while find_checkpoint(out)[0] is None:
            assert first.poll() is None, first.stdout.read().decode()
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.2)
        config_before = (out / "config.yml").read_text()
        t0 = time.monotonic()
        second = subprocess.run([sys.executable, "-c", _cli_script(_toy_argv(
            toy_cfg, out, "--seed", "2", "--timesteps", "512"))], cwd=str(tmp_path),
            capture_output=True, text=True, timeout=120)
        assert second.returncode == 1, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1, second.stderr
        assert f"in use by pid {first.pid} on host" in lines[0] and "started" in lines[0]
        print(f"second writer refused after {time.monotonic() - t0:.1f} s")
        assert time.monotonic() - t0 < 30  # at once: before torch is even imported
        assert (out / "config.yml").read_text() == config_before  # seed 1 untouched
        assert first.poll() is None  # the first run goes on
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
    lock = json.loads((out / "train.lock").read_text())
    assert lock["pid"] == first.pid  # SIGKILL left the lock file behind
    from train.__main__ import main  # the third writer: this process (the holder is dead)

    assert main(["--out", str(out), "--resume", "--timesteps", "2048", "--no-progress"]) == 0
    assert f"taking over the stale lock of pid {first.pid}" in capsys.readouterr().out
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["seed"] == 1 and run["status"] == "completed"
    assert (out / "train.lock").read_text() == ""  # released at the end


def test_lock_in_process(tmp_path):
    from train.lock import RunLock, RunLockedError

    with RunLock(tmp_path, command="a"):
        with pytest.raises(RunLockedError, match=f"pid {os.getpid()}"):
            RunLock(tmp_path).acquire()
    with RunLock(tmp_path):  # released: free again, no take-over message
        pass


# ---- resume survives damage ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def damaged_source(tmp_path_factory):
    """A toy run with two checkpoints kept (step 768 and 1024)."""
    toy.register()
    d = tmp_path_factory.mktemp("src")
    cfgf = d / "toy.yml"
    cfgf.write_text(toy.TOY_CONFIG)
    out = d / "run"
    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, config_file=str(cfgf),
                       overrides={"out": str(out), "eval_freq": 0, "progress_bar": False, "verbose": 0,
                                  "checkpoint_freq": 256, "timesteps": 1024})
    train(cfg, log=lambda s: None)
    names = sorted(p.name for p in (out / "checkpoints").glob("step-*"))
    assert names == ["step-000000000768", "step-000000001024"]
    return out


def _truncate(p: Path) -> None:
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize("damage", ["model.zip", "vecnormalize.pkl", "state.json", "policy.safetensors",
                                    "manifest.json", "missing model.zip", "latest.json"])
def test_resume_falls_back_to_newest_intact_checkpoint(tmp_path, damaged_source, damage):
    out = tmp_path / "run"
    shutil.copytree(damaged_source, out)
    newest = out / "checkpoints" / "step-000000001024"
    if damage == "latest.json":
        _truncate(out / "checkpoints" / "latest.json")
    elif damage.startswith("missing "):
        (newest / damage.split()[1]).unlink()
    else:
        _truncate(newest / damage)
    cfg = read_config(out)
    cfg.timesteps = 1280
    messages: list[str] = []
    s = train(cfg, resume=True, log=messages.append)
    resumed_from = s["num_timesteps"] - s["steps_this_session"]
    said = " ".join(messages)
    if damage == "latest.json":  # only the pointer is lost: the newest checkpoint is intact
        assert resumed_from == 1024 and "latest.json: unreadable" in said
    else:
        assert resumed_from == 768
        assert "step-000000001024" in said and "resuming from step-000000000768" in said
        assert "model.zip.zip" not in said
        word = damage.split()[-1]
        assert word in said, said
    assert s["status"] == "completed" and s["num_timesteps"] == 1280


def test_resume_with_no_intact_checkpoint_is_one_line(tmp_path, damaged_source, toy_cfg):
    out = tmp_path / "run"
    shutil.copytree(damaged_source, out)
    for ck in (out / "checkpoints").glob("step-*"):
        (ck / "model.zip").unlink()
    r = subprocess.run([sys.executable, "-c", _cli_script(["--out", str(out), "--resume", "--no-progress"])],
                       cwd=str(tmp_path), capture_output=True, text=True, timeout=120)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "no intact checkpoint" in lines[0] and "model.zip missing" in lines[0]
    assert "model.zip.zip" not in lines[0]


# ---- clean command-line errors ------------------------------------------------------------------
TRAIN_ERRORS = [
    (["--env", "quad_env/RandomTrak-v0"], "--env", "did you mean 'quad_env/RandomTrack-v0'"),
    (["--residual", "adaptve"], "--residual", "did you mean 'adaptive'"),
    (["--eval-tracks", "helx-uncertain"], "--eval-tracks", "did you mean 'helix-uncertain'"),
    (["--eval-tracks", "flip-uncertain"], "--eval-tracks", "choose from"),
    (["--eval-tracks", "validaton"], "--eval-tracks", "did you mean 'validation'"),
    (["--timesteps", "-5"], "--timesteps", ">= 1"),
    (["--timesteps", "0"], "--timesteps", ">= 1"),
    (["--algo", "ppp"], "--algo", "did you mean 'ppo'"),
    (["--hp", "n_step=128"], "--hp", "did you mean 'n_steps'"),
    (["--hp", "gamma"], "--hp", "KEY=VALUE"),
    (["--hp", "n_steps=abc"], "--hp", "bad hyperparameter value"),
    (["--hp", "learning_rate=lin_x"], "--hp", "bad hyperparameter value"),
    (["--env-kwarg", "randomise={}"], "--env-kwarg", "randomise"),
    (["--n-envs", "0"], "--n-envs", ">= 1"),
    (["--config", "no-such.yml"], "--config", "no such file"),
    (["--resume"], "--resume", "--out"),
    (["--entry", "quad_env/RandomTrack-v0:residual-command"], "--entry", "pass --residual BASE"),
    (["--entry", "quad_env/RandomTrack-v0:scratch-ctbr50", "--residual", "adaptive"], "--entry",
     "drop --residual"),
    (["--entry", "quad_env/RandomTrack-v0:nope"], "--entry", "no hyperparameters"),
]


def test_the_validation_set_is_a_known_eval_track():
    from train.__main__ import _check_tracks

    _check_tracks(["validation", "figure8-uncertain"])  # no SystemExit


@pytest.mark.parametrize("argv,flag,text", TRAIN_ERRORS, ids=[" ".join(a) for a, _, _ in TRAIN_ERRORS])
def test_train_bad_argument_is_one_line_exit_2_no_folder(tmp_path, capsys, argv, flag, text):
    from train.__main__ import main

    out = tmp_path / "run"
    full = argv if argv == ["--resume"] else [*argv, "--out", str(out)]
    with pytest.raises(SystemExit) as e:
        main(full)
    assert e.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert flag in lines[0] and text in lines[0], lines[0]
    assert not out.exists()


def test_timesteps_rounding_is_stated_up_front(tmp_path, toy_cfg, capsys):
    from train.__main__ import main

    out = tmp_path / "run"
    # 4 envs x 64 steps = 256 env steps per PPO rollout
    assert main(_toy_argv(toy_cfg, out, "--timesteps", "300")) == 0
    said = capsys.readouterr().out
    assert "timesteps 300 rounded up to 512" in said
    assert said.index("rounded up") < said.index("completed")
    run = json.loads((out / "run.json").read_text())
    assert run["num_timesteps"] == 512 and run["config"]["timesteps"] == 512


def test_train_without_the_train_extra_names_it(tmp_path):
    script = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(ROOT)!r})
        sys.modules["stable_baselines3"] = None
        from train.__main__ import main
        main(["--out", {str(tmp_path / 'run')!r}])
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "quad_env[train]" in lines[0] and "stable-baselines3" in lines[0], r.stderr
    assert not (tmp_path / "run").exists()


EVALUATE_ERRORS = [
    (["compare", "--policies", "adaptve"], "--policies", "did you mean 'adaptive'"),
    (["compare", "--tracks", "helx"], "--tracks", "did you mean 'helix'"),
    (["compare", "--conditions", "uncertian"], "--conditions", "did you mean 'uncertain'"),
    (["compare", "--episodes", "0"], "--episodes", ">= 1"),
    (["compare", "--run", "x"], "--run", "NAME=DIR"),
    (["bench", "plnt"], "which", "did you mean 'plant'"),
    (["bnch"], "command", "did you mean 'bench'"),
]


@pytest.mark.parametrize("argv,flag,text", EVALUATE_ERRORS, ids=[" ".join(a) for a, _, _ in EVALUATE_ERRORS])
def test_evaluate_bad_argument_is_one_line_exit_2(tmp_path, capsys, argv, flag, text):
    from evaluate.__main__ import main

    out = tmp_path / "o"
    with pytest.raises(SystemExit) as e:
        main(argv + (["--out", str(out)] if argv[0] == "compare" else []))
    assert e.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and text in lines[0], lines
    assert not out.exists()


def test_compare_quick_honours_tracks(tmp_path):
    from evaluate.__main__ import main

    assert main(["compare", "--quick", "--tracks", "hover", "--policies", "adaptive", "--conditions",
                 "nominal", "--no-plot", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["tracks"] == ["hover"] and {r["track"] for r in data["rows"]} == {"hover"}
    assert data["episodes"] == 2 and data["duration"] == 3.0


def test_checkpoint_from_before_manifests_is_accepted_with_a_note(tmp_path):
    root = tmp_path / "checkpoints"
    old = root / "step-000000000100"
    old.mkdir(parents=True)
    (old / "model.zip").write_bytes(b"PK old model")
    (old / "state.json").write_text('{"num_timesteps": 100}')
    (root / "step-000000000200").mkdir()  # incomplete: no state.json, no manifest
    folder, notes = find_checkpoint(tmp_path)
    assert folder == old
    assert notes == ["step-000000000200: manifest.json missing",
                     "step-000000000100: written before manifests, not verified"]


def test_an_architecture_the_safe_format_does_not_cover_still_checkpoints(tmp_path, toy_cfg, monkeypatch,
                                                                           capsys):
    from train import export as export_module

    def refuse(model):
        raise ValueError("only PPO MlpPolicy (flatten features, no squashing) can be exported")

    monkeypatch.setattr(export_module, "mlp_from_sb3", refuse)
    out = tmp_path / "run"
    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, config_file=str(toy_cfg),
                       overrides={"out": str(out), "eval_freq": 0, "progress_bar": False, "verbose": 0,
                                  "checkpoint_freq": 256, "timesteps": 512})
    s = train(cfg, log=lambda m: None)
    assert s["status"] == "completed"
    assert find_checkpoint(out)[0] is not None and not (out / "policy.safetensors").exists()
    assert "no policy.safetensors in checkpoints" in capsys.readouterr().out


# ---- resume unpickles nothing ---------------------------------------------------------------------
def _poison_checkpoint(ck: Path, marker: Path) -> None:
    """Replace the checkpoint's pickles (the zip's ``data`` entry, ``vecnormalize.pkl``) by
    payloads that write ``marker`` when unpickled, and re-sign the manifest (as an attacker who
    hands over a run folder would)."""
    import zipfile

    from tests.policies.test_pretrained import _malicious_pickle, _malicious_zip
    from train.checkpoint import write_manifest

    evil = _malicious_zip(ck.parent / "evil.zip", marker)
    with zipfile.ZipFile(ck / "model.zip") as src, zipfile.ZipFile(evil) as bad, \
            zipfile.ZipFile(ck / "model.new.zip", "w") as dst:
        for name in src.namelist():
            dst.writestr(name, bad.read("data") if name == "data" else src.read(name))
    os.replace(ck / "model.new.zip", ck / "model.zip")
    evil.unlink()
    _malicious_pickle(ck / "vecnormalize.pkl", marker)
    (ck / "manifest.json").unlink()
    write_manifest(ck)


def _interrupted_run(out: Path, toy_cfg, at: int, timesteps: int) -> Path:
    """A toy PPO run stopped (as by Ctrl-C) at ``at`` steps: its checkpoint folder."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAt(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= at:
                raise KeyboardInterrupt("interrupted by test")
            return True

    cfg = build_config(algo="ppo", env_id=toy.TOY_ID, config_file=str(toy_cfg),
                       overrides={"out": str(out), "eval_freq": 0, "progress_bar": False, "verbose": 0,
                                  "checkpoint_freq": 10**9, "timesteps": timesteps})
    with pytest.raises(KeyboardInterrupt):
        train(cfg, callbacks=[StopAt()], log=lambda m: None)
    return find_checkpoint(out)[0]


def test_resume_runs_no_code_from_the_run_folder(tmp_path, toy_cfg):
    out = tmp_path / "run"
    ck = _interrupted_run(out, toy_cfg, at=512, timesteps=1024)
    stats = json.loads((ck / "vecnormalize.json").read_text())
    assert stats["obs_rms"]["count"] > 500  # the statistics are there without the pickle
    marker = tmp_path / "pwned"
    _poison_checkpoint(ck, marker)
    s = train(read_config(out), resume=True, log=lambda m: None)
    assert not marker.exists()
    assert s["status"] == "completed" and s["num_timesteps"] - s["steps_this_session"] == 512


def test_resume_of_a_checkpoint_with_only_a_pickled_normalization_needs_the_opt_in(tmp_path, toy_cfg):
    from train.checkpoint import write_manifest
    from train.run import UnsafeResumeError

    out = tmp_path / "run"
    ck = _interrupted_run(out, toy_cfg, at=256, timesteps=512)
    (ck / "vecnormalize.json").unlink()  # as written before the JSON existed
    (ck / "manifest.json").unlink()
    write_manifest(ck)
    with pytest.raises(UnsafeResumeError, match="--unsafe-allow-pickle"):
        train(read_config(out), resume=True, log=lambda m: None)
    s = train(read_config(out), resume=True, log=lambda m: None, unsafe_allow_pickle=True)
    assert s["status"] == "completed"

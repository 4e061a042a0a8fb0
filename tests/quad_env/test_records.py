"""Each packed record is declared once (``quad_env.records``); the docs and the envs follow it."""

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

import quad_env  # noqa: F401  (registers the envs)
from quad_env import records as rec
from quad_env.envs.options import EnvOptions
from quad_env.envs.quadrotor_env import QuadrotorEnv
from quad_env.envs.vector_env import QuadrotorVectorEnv

ROOT = Path(__file__).resolve().parents[2]
RECORDS = [v for v in vars(rec).values() if isinstance(v, rec.Record)]


@pytest.mark.parametrize("record", RECORDS, ids=lambda r: r.name)
def test_fields_are_contiguous_and_named_once(record):
    o = 0
    for f in record.fields:
        assert record.offset(f.name) == o
        assert record.slice(f.name) == slice(o, o + f.size)
        o += f.size
    assert o == record.size
    assert len(set(record.names)) == len(record.names)


def test_a_record_refuses_duplicates_and_unknown_names():
    with pytest.raises(ValueError, match="twice"):
        rec.Record("r", [rec.Field("a", 1), rec.Field("a", 2)])
    with pytest.raises(KeyError, match="no field 'b'"):
        rec.Record("r", [rec.Field("a", 1)]).offset("b")


def test_the_kernels_constants_are_the_declarations():
    assert rec.STATE_DIM == rec.PLANT_STATE.size == 22
    assert rec.S_ROT == rec.PLANT_STATE.offset("rotation")
    assert rec.X_ROT == rec.X_STATE + rec.S_ROT
    assert rec.OBS_DIM == rec.OBSERVATION.size == 50
    assert rec.TRAJ_OUT == rec.REFERENCE.size
    assert rec.EVENT.names[2:] == rec.EVENT_PARAMS.names
    assert rec.REWARD_TERMS[rec.T_TERMINATION] == "termination"
    for name in rec.EVENT_PARAMS.names:  # an event writes the parameter of its own name
        assert rec.EVENT_PARAMS.field(name).size == rec.PLANT_PARAMS.field(name).size


@pytest.mark.parametrize("options", [{}, {"preview_steps": 3, "action_history": 2},
                                     {"privileged": True, "action_history": 1}])
def test_env_observation_follows_the_declaration(options):
    env = QuadrotorEnv("helix-nominal", obs_options=options)
    layout = rec.obs_layout(**options)
    assert env.obs_layout == layout
    lo, hi = rec.obs_bounds(env.config, **options)
    np.testing.assert_array_equal(env.observation_space.low, lo)
    np.testing.assert_array_equal(env.observation_space.high, hi)
    width = max(s.stop for s in layout.values())
    assert env.observation_space.shape == (width,)


def test_select_indices_reads_one_layout_from_another():
    wide = rec.obs_layout(preview_steps=2, privileged=True)
    names = [n for n, _ in rec.layout_fields(rec.OBS_LAYOUT)]
    idx = rec.select_indices(wide, names)
    np.testing.assert_array_equal(idx, np.arange(rec.OBS_DIM))
    with pytest.raises(KeyError, match="no entries"):
        rec.select_indices(rec.OBS_LAYOUT, ["preview_position"])


def _tables(text: str, header: str):
    rows = []
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.replace(" ", "").startswith(header):
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                rows.append([c.strip() for c in lines[j].strip("|").split("|")])
                j += 1
    return rows


@pytest.mark.parametrize("path", ["README.md", "quad_env/envs/README.md"])
def test_readme_observation_tables_match_the_declaration(path):
    rows = _tables((ROOT / path).read_text(), "|slice|name|")
    assert rows, f"no observation table in {path}"
    covered = []
    for sl, names, _ in rows:
        start, stop = (int(v) for v in sl.split(":"))
        entries = re.findall(r"`(\w+)`", names)
        assert entries, (path, sl)
        parts = [rec.OBS_LAYOUT[n] for n in entries]
        assert parts[0].start == start and parts[-1].stop == stop, (path, sl, entries)
        for a, b in zip(parts, parts[1:]):
            assert a.stop == b.start, (path, sl, entries)
        covered.extend(entries)
    assert covered == list(rec.OBS_LAYOUT), path


def test_design_observation_table_matches_the_declaration():
    rows = _tables((ROOT / "docs/DESIGN.md").read_text(), "|name|size|meaning|")
    assert [(r[0], int(r[1])) for r in rows] == [(f.name, f.size) for f in rec.OBSERVATION.fields]


@pytest.mark.parametrize("env_cls", [QuadrotorEnv, QuadrotorVectorEnv])
def test_both_envs_take_the_declared_options(env_cls):
    params = inspect.signature(env_cls).parameters
    for f in dataclasses.fields(EnvOptions):
        assert params[f.name].default == f.default
        assert f"- `{f.name}`:" in env_cls.__doc__  # documented from the same declaration
    with pytest.raises(TypeError, match="did you mean 'imu'"):
        env_cls(imus=True)

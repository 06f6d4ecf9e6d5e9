"""sil.gym: the Gymnasium environment rovertrac/Traction-v0 (docs/gym.md)."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

gymnasium = pytest.importorskip("gymnasium")

import sil.gym  # noqa: E402,F401  (registers the env)
from sil.gym import ENV_ID, TractionEnv  # noqa: E402
from sil.scenario import ScenarioError  # noqa: E402

CASE1 = "scenarios/thesis-ch5-case1.yaml"
# sensor noise on, so that the episode's seed matters (no shipped scenario has noise)
NOISY = ["sensing.noise.yaw_rad=0.001", "sensing.noise.wheel_rate_radps=0.01"]


def _make(duration=0.3, **kw):
    kw.setdefault("variant", "optimal")
    sets = [f"sim.duration_s={duration}", *kw.pop("sets", [])]
    return gymnasium.make(ENV_ID, scenario=CASE1, sets=sets, **kw)


def test_check_env_passes():
    from gymnasium.utils.env_checker import check_env

    for mode in ("residual", "torques"):
        env = _make(0.3, action_mode=mode)
        check_env(env.unwrapped, skip_render_check=True)
        env.close()


def _episode(env, seed, n, action_seed):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(action_seed)
    out = [obs]
    rewards = []
    for _ in range(n):
        a = 0.05 * env.action_space.sample()  # random residuals up to 5 N m / 2.5 N m
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return out, rewards


def _same(a, b):
    return len(a) == len(b) and all(x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
                                    for x, y in zip(a, b))


def test_reset_with_a_seed_gives_the_same_episode_bit_for_bit():
    env = _make(2.05, sets=NOISY)
    a, ra = _episode(env, 7, 200, 3)
    b, rb = _episode(env, 7, 200, 3)
    c, _ = _episode(env, 8, 200, 3)
    env.close()
    assert len(a) == 201 and _same(a, b) and ra == rb
    assert not _same(a, c)  # the seed reaches the sensor noise


def _columns(path):
    t = pq.read_table(path)
    return {c: t[c].to_numpy(zero_copy_only=False) for c in t.column_names}


def test_residual_zero_reproduces_rovertrac_run(tmp_path):
    """A residual episode of zero actions is `rovertrac run` of that scenario and variant: every column
    of timeseries.parquet equal bit for bit (and the same summary metrics)."""
    from sil.cli import main

    sets = ["sim.duration_s=1.0", "sim.seed=5"]
    env = gymnasium.make(ENV_ID, scenario=CASE1, variant="optimal", sets=sets, action_mode="residual",
                         record_dir=str(tmp_path / "gym"))
    env.reset(seed=5)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, info = env.step(np.zeros(7))
        steps, done = steps + 1, term or trunc
    env.close()
    assert trunc and not term and info["status"] == "ok" and steps == 100
    rc = main(["run", CASE1, "--variant", "optimal", *[x for s in sets for x in ("--set", s)], "--no-recording",
               "--no-figures", "--quiet", "--out", str(tmp_path / "run")])
    assert rc == 0
    g, r = _columns(info["run_dir"] + "/timeseries.parquet"), _columns(str(tmp_path / "run" / "timeseries.parquet"))
    assert g.keys() == r.keys() and len(g) > 100
    differ = [c for c in g if g[c].dtype != r[c].dtype or
              (g[c].tobytes() != r[c].tobytes() if g[c].dtype != object else list(g[c]) != list(r[c]))]
    assert differ == []
    assert info["summary"]["tracking"] == __import__("json").load(open(tmp_path / "run" / "summary.json"))["tracking"]


def test_torques_mode_applies_the_action_and_reports_truth(tmp_path):
    env = gymnasium.make(ENV_ID, scenario=CASE1, variant="optimal", sets=["sim.duration_s=0.2"], action_mode="torques",
                         record_dir=str(tmp_path))
    env.reset(seed=0)
    acts = []
    done = False
    rng = np.random.default_rng(1)
    while not done:
        a = np.concatenate([rng.uniform(5.0, 15.0, 6), [0.0]])
        acts.append(a)
        _, reward, term, trunc, info = env.step(a)
        done = term or trunc
        tr = info["truth"]
        # the reward as docs/gym.md states it, from the info's own truth
        assert tr["force"].shape == (6, 3) and np.all(tr["ratio"] >= 0)
        assert info["estimates"]["n_hat"].shape == (6,)
    env.close()
    cols = _columns(info["run_dir"] + "/timeseries.parquet")
    applied = np.stack([cols[f"cmd.tau_wheels.{w}"] for w in ("FL", "FR", "CL", "CR", "RL", "RR")], axis=1)
    assert np.array_equal(applied[:-1], np.array(acts)[:, :6])  # the last row commands no hold: zero
    assert np.array_equal(applied[-1], np.zeros(6))
    space = env.unwrapped.action_space
    assert space.shape == (7,) and np.all(space.high[:6] == 100.0) and space.high[6] == 50.0


def test_reward_is_the_documented_sum():
    env = _make(0.1, variant="pinv")
    u = env.unwrapped
    env.reset(seed=0)
    for _ in range(3):
        _, reward, *_, info = env.step(np.zeros(7))
        # -(w_e |e| + w_rho max rho): e the controller's output error at the next sample, rho of the hold
        e = u._episode._last_record["e"]
        f = info["truth"]["force"]
        n = f[:, 2]  # the twin's first hold reports no contact force yet: its ratios count 0
        rho = np.where(n > 0, np.hypot(f[:, 0], f[:, 1]) / np.where(n > 0, n, 1.0), 0.0)
        assert reward == -(u.w_error * float(np.hypot(*e)) + u.w_ratio * float(rho.max()))
    env.close()


@pytest.mark.parametrize("bad, what", [(np.zeros(6), "shape"), (np.full(7, np.nan), "not finite"),
                                       ([0, 0, 0, np.inf, 0, 0, 0], "not finite"), ("x", "not a vector")])
def test_bad_actions_are_a_value_error_naming_the_action(bad, what):
    env = _make(0.1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"^action: .*{what}"):
        env.step(bad)
    env.step(np.zeros(7))  # the episode goes on
    env.close()


def test_unknown_scenario_or_variant_is_the_scenarios_one_line_error(tmp_path):
    with pytest.raises(ScenarioError) as e:
        TractionEnv(str(tmp_path / "nope.yaml"))
    assert "\n" not in str(e.value) and "no such file" in str(e.value)
    with pytest.raises(ScenarioError) as e:
        TractionEnv(CASE1, variant="nope")
    assert "\n" not in str(e.value) and "nope" in str(e.value)
    with pytest.raises(ValueError, match="action_mode"):
        TractionEnv(CASE1, action_mode="speed")


def test_async_vector_env_with_two_workers_matches_single_envs():
    kw = dict(scenario=CASE1, variant="optimal", sets=["sim.duration_s=0.2", *NOISY], action_mode="residual")
    venv = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make(ENV_ID, **kw)] * 2)
    obs, _ = venv.reset(seed=[7, 8])
    seq = [obs]
    for _ in range(10):
        obs, *_ = venv.step(np.zeros((2, 7)))
        seq.append(obs)
    venv.close()
    for i, seed in enumerate((7, 8)):
        env = gymnasium.make(ENV_ID, **kw)
        o, _ = env.reset(seed=seed)
        single = [o] + [env.step(np.zeros(7))[0] for _ in range(10)]
        env.close()
        assert all(np.array_equal(s[k][i], x[k]) for s, x in zip(seq, single) for k in x)

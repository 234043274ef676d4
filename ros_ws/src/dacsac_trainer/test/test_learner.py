"""Learner: delayed learning, routing, version, weights payload, SAC-Discrete, TD3, baselines."""

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch
import yaml
from dacsac_policy.policy import Policy
from dacsac_trainer.config import BASELINES, DEFAULT_CONFIG_PATH, ConfigError, TrainConfig, load_config
from dacsac_trainer.learner import Learner
from dacsac_trainer.rollout import run_episode
from toy_env import ToyCorridor, small_overrides
from uav_sim.config import EnvConfig


def _params(learner: Learner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in learner.agent.critic.parameters()] + [
        p.detach().clone() for p in learner.agent.actor.parameters()
    ]


def _fill(learner: Learner, env: ToyCorridor, episodes: int, seed: int = 0) -> None:
    """At least ``episodes`` episodes, and more until the pools hold enough for an update."""
    i = 0
    while i < episodes or (not learner.ready() and i < 200):
        res = run_episode(env, lambda o: learner.act(o), seed=seed + i)
        learner.observe_episode(res.transitions, res.success)
        i += 1


def test_delayed_learning_makes_no_updates_mid_episode(small_config):
    env = ToyCorridor()
    learner = Learner.from_env(env, small_config)
    _fill(learner, env, 8)
    assert learner.ready() and learner.total_updates > 0
    before, updates, version = _params(learner), learner.total_updates, learner.version
    res = run_episode(env, lambda o: learner.act(o), seed=99)
    for t in res.transitions:
        stats = learner.add_transition(t)
        assert stats.n_updates == 0 and learner.total_updates == updates and learner.version == version
    for a, b in zip(before, _params(learner), strict=True):
        assert torch.equal(a, b)
    stats = learner.end_episode(res.success)
    expected = int(len(res.transitions) * small_config.learning.update_ratio + learner._credit + 1e-9)
    assert stats.n_updates in (expected, expected - 1) and stats.n_updates > 0
    assert learner.version == version + 1 and stats.version == version + 1
    assert not all(torch.equal(a, b) for a, b in zip(before, _params(learner), strict=True))


def test_no_delay_ablation_updates_every_step(small_config):
    cfg = small_config.with_overrides(BASELINES["no-delay"]).with_overrides(
        {"learning": {"update_ratio": 1.0}}
    )
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    _fill(learner, env, 8)
    res = run_episode(env, lambda o: learner.act(o), seed=50)
    counts = [learner.add_transition(t).n_updates for t in res.transitions]
    assert all(c == 1 for c in counts), counts
    assert learner.end_episode(res.success).n_updates == 0


def test_routing_to_pools_and_weights_payload(small_config):
    env = ToyCorridor()
    learner = Learner.from_env(env, small_config)
    res_s = None
    for seed in range(200):
        res = run_episode(env, lambda o: learner.act(o), seed=seed)
        if res.success:
            res_s = res
            break
    assert res_s is not None
    assert learner.observe_episode(res_s.transitions, True).pool == "success"
    res_f = run_episode(env, lambda o: learner.act(o), seed=1000)
    assert learner.observe_episode(res_f.transitions, False).pool == "failure"
    sizes = learner.pool.sizes()
    assert sizes == {"success": len(res_s.transitions), "failure": len(res_f.transitions)}
    version, payload = learner.actor_weights()
    policy = Policy.from_weights(payload)
    assert policy.version == version
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(
        policy.act(obs["depth"], obs["state"]), learner.act(obs, deterministic=True), rtol=1e-5, atol=1e-6
    )


@pytest.mark.parametrize("baseline", ["td3", "sac-no-attention", "ebp", "discrete"])
def test_baselines_run_updates(baseline):
    cfg = TrainConfig().with_overrides(small_overrides()).with_overrides(BASELINES[baseline])
    env = ToyCorridor(discrete=cfg.action_mode == "discrete")
    learner = Learner.from_env(env, cfg)
    _fill(learner, env, 6)
    res = run_episode(env, lambda o: learner.act(o), seed=500)
    assert learner.observe_episode(res.transitions, res.success).n_updates > 0
    assert all(np.isfinite(p.detach().numpy()).all() for p in learner.agent.critic.parameters())
    a = learner.act(env.reset(seed=1)[0], deterministic=True)
    if cfg.action_mode == "discrete":
        assert isinstance(a, int)
    else:
        assert a.shape == (2,)


def test_n_step_batches_reach_the_update(small_config):
    """sac.n_step 3: batches carry m-step returns with discount gamma^m (m <= 3, shorter only at an
    episode's end), and the SAC update trains on them."""
    cfg = small_config.with_overrides({"sac": {"n_step": 3}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    _fill(learner, env, 8)
    batch = learner.sample_batch()
    gamma = cfg.sac.gamma
    powers = np.round(np.log(batch["discount"].numpy()) / np.log(gamma)).astype(int)
    assert set(powers.tolist()) <= {1, 2, 3} and 3 in powers
    np.testing.assert_allclose(batch["discount"].numpy(), gamma**powers, rtol=1e-6)
    before = _params(learner)
    learner.agent.update(batch)
    assert not all(torch.equal(a, b) for a, b in zip(before, _params(learner), strict=True))
    with pytest.raises(ConfigError, match="n_step"):
        cfg.with_overrides({"sac": {"n_step": 0}})


def test_config_yaml_and_errors(tmp_path):
    cfg = load_config()
    assert cfg == TrainConfig()  # default.yaml spells out the dataclass defaults
    p = tmp_path / "c.yaml"
    p.write_text("sac: {batch_size: 64}\nnetwork: {encoder: {channels: [4, 8, 8, 8]}}\n")
    c = TrainConfig.from_yaml(p)
    assert c.sac.batch_size == 64 and c.network.encoder.channels == (4, 8, 8, 8)
    p.write_text("sac: {bach_size: 64}\n")
    with pytest.raises(ConfigError, match="bach_size"):
        TrainConfig.from_yaml(p)
    with pytest.raises(ConfigError):
        TrainConfig().with_overrides({"algo": "ppo"})


def test_actor_with_own_encoder_and_drq_augmentation():
    over = {"network": {"actor_shares_encoder": False}, "augment": {"random_shift": True, "pad": 2}}
    cfg = TrainConfig().with_overrides(small_overrides()).with_overrides(over)
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    assert learner.agent.actor.encoder is not learner.agent.critic.encoder
    before = [p.detach().clone() for p in learner.agent.actor.encoder.parameters()]
    _fill(learner, env, 6)
    res = run_episode(env, lambda o: learner.act(o), seed=501)
    assert learner.observe_episode(res.transitions, res.success).n_updates > 0
    after = list(learner.agent.actor.encoder.parameters())
    assert not all(torch.equal(a, b) for a, b in zip(before, after, strict=True))


def test_random_shift_moves_images_by_at_most_pad():
    from dacsac_trainer.sac import random_shift

    x = torch.zeros(64, 1, 8, 8)
    x[:, 0, 4, 4] = 1.0
    y = random_shift(x, 2, torch.Generator().manual_seed(0))
    assert y.shape == x.shape and torch.allclose(y.sum((1, 2, 3)), torch.ones(64))
    pos = y[:, 0].flatten(1).argmax(1)
    rows, cols = pos // 8, pos % 8
    assert (rows - 4).abs().max() <= 2 and (cols - 4).abs().max() <= 2
    assert len(set(pos.tolist())) > 5


def test_discrete_table_is_the_envs_in_the_learner_the_payload_and_the_policy(small_config):
    """One source of truth: uav_sim EnvConfig.discrete_table() of the config's env section is what the
    learner trains, what its weights payload carries and what a Policy (policy_node) maps indices to."""
    from dacsac_policy.policy import DEFAULT_DISCRETE_ACTIONS
    from dacsac_trainer.action_bounds import discrete_table
    from uav_sim.env import CorridorEnv, EnvConfig

    assert EnvConfig().discrete_table() == DEFAULT_DISCRETE_ACTIONS  # for payloads without a table
    for env in ({}, {"v_max": 3.0, "v_min": 1.0, "yaw_rate_max": 0.5}):
        cfg = small_config.with_overrides({"action_mode": "discrete", "env": {**small_config.env, **env}})
        table = EnvConfig(**{**cfg.env, "action_mode": "discrete"}).discrete_table()
        assert discrete_table(cfg) == table
        learner = Learner(cfg, n_actions=3, seed=0)
        assert learner.discrete_actions == table
        policy = Policy.from_weights(learner.actor_weights()[1])
        assert policy.config.kind == "categorical" and policy.discrete_actions == table
        assert [policy.twist(i) for i in range(3)] == list(table)
        with pytest.raises(ValueError):
            policy.twist(3)
        env_obj = CorridorEnv(config=EnvConfig(**{**cfg.env, "action_mode": "discrete"}))
        assert Learner.from_env(env_obj, cfg, seed=0).discrete_actions == table
    assert Learner(small_config, seed=0).discrete_actions is None  # continuous


def test_payload_says_uniform_exploration_until_warmup_steps_are_learned(small_config):
    """The data-acquisition stage travels with the weights: policy nodes sample uniform actions until
    the learned episodes hold ``warmup_steps`` transitions, then the actor's."""
    cfg = small_config.with_overrides({"learning": {"warmup_steps": 30}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    assert learner.in_warmup and Policy.from_weights(learner.actor_weights()[1]).random_actions
    while learner.total_steps < 30:
        res = run_episode(env, lambda o: learner.act(o), seed=learner.episodes)
        learner.observe_episode(res.transitions, res.success)
        assert learner.in_warmup == (learner.total_steps < 30)
    assert not learner.in_warmup and not Policy.from_weights(learner.actor_weights()[1]).random_actions


class _Scripted:
    """An env whose episode i (by reset seed) arrives when outcomes[seed - base] is True (one step)."""

    def __init__(self, outcomes: list[bool], base: int) -> None:
        self.outcomes, self.base, self.seeds = outcomes, base, []

    def reset(self, seed=None, options=None):
        self.seeds.append(seed)
        self.ok = self.outcomes[seed - self.base]
        return {"depth": np.ones((1, 16, 16), np.float32), "state": np.zeros(2, np.float32)}, {}

    def step(self, action):
        outcome = "arrived" if self.ok else "collision"
        obs = {"depth": np.ones((1, 16, 16), np.float32), "state": np.zeros(2, np.float32)}
        return obs, 1.0 if self.ok else -1.0, True, False, {"outcome": outcome}


def test_evaluation_stops_once_it_cannot_pass_and_held_passes_stop_training(small_config, tmp_path):
    """eval.early_reject: 50 rounds at target 0.95 allow 2 failures; the third ends the evaluation, which
    then cannot be best.pt. HeldEvaluation: stop_after_passes passing evaluations in a row end training."""
    from dacsac_trainer.run import HeldEvaluation, periodic_evaluation

    cfg = small_config.with_overrides({"eval": {"every_episodes": 10, "episodes": 50, "target_success": 0.95,
                                                "early_reject": True, "stop_after_passes": 2}})
    learner = Learner.from_env(ToyCorridor(), cfg)
    seed = 1000
    outcomes = [True] * 50
    for i in (3, 7, 20):
        outcomes[i] = False
    env = _Scripted(outcomes, seed)
    assert periodic_evaluation(learner, env, 9, -1.0, tmp_path, seed) is None  # not due
    ev = periodic_evaluation(learner, env, 10, -1.0, tmp_path, seed)
    assert ev["rejected"] and ev["rounds"] == 21 and not ev["passed"]
    assert ev["success_rate"] == pytest.approx(18 / 21) and ev["score"] == pytest.approx(18 / 21 - 1)
    assert ev["best"] and (tmp_path / "best.pt").is_file()  # cut short, but the best there is so far
    outcomes[20] = True  # two failures in 50: passes (0.96), complete: ranks above any cut-short one
    ev2 = periodic_evaluation(learner, _Scripted(outcomes, seed), 20, ev["score"], tmp_path, seed)
    assert ev2["rounds"] == 50 and ev2["passed"] and ev2["best"] and ev2["score"] == pytest.approx(0.96)
    outcomes[0] = outcomes[1] = outcomes[2] = False  # cut short at round 3: never above a complete one
    ev3 = periodic_evaluation(learner, _Scripted(outcomes, seed), 30, ev2["score"], tmp_path, seed)
    assert ev3["rejected"] and not ev3.get("best")
    full = periodic_evaluation(learner.__class__.from_env(ToyCorridor(), cfg.with_overrides(
        {"eval": {"early_reject": False}})), _Scripted([False] * 50, seed), 10, -1.0, tmp_path / "x", seed)
    assert full["rounds"] == 50 and full["success_rate"] == 0.0 and not full["rejected"]

    held = HeldEvaluation(2)
    for result, passes, stop in ((ev2, 1, False), (ev, 0, False), (ev2, 1, False), (ev2, 2, True)):
        held.record(result)
        assert (held.passes, held.stop) == (passes, stop)
    assert not HeldEvaluation(0, passes=5).stop  # 0 = never stop early


def test_config_extends_another_file(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump({"sac": {"batch_size": 64}, "eval": {"episodes": 30}}))
    child = tmp_path / "child.yaml"
    child.write_text("extends: base.yaml\neval:\n  every_episodes: 5\n")
    cfg = TrainConfig.from_yaml(child)
    assert (cfg.sac.batch_size, cfg.eval.episodes, cfg.eval.every_episodes) == (64, 30, 5)
    loop = tmp_path / "loop.yaml"
    loop.write_text("extends: loop.yaml\n")
    with pytest.raises(ConfigError, match="extend itself"):
        TrainConfig.from_yaml(loop)
    shipped = TrainConfig.from_yaml(DEFAULT_CONFIG_PATH.parent / "make_train_learner.yaml")
    # make train's learner: default.yaml with 3-step targets, its evaluation schedule, and for discrete
    # and classified actors the one-speed table with 0.6 rad/s turns and a 0.1 log 3 target entropy
    # (docs/learner.md)
    assert shipped.eval.stop_after_passes == 1
    assert shipped.sac == dataclasses.replace(load_config().sac, n_step=3, discrete_target_entropy_ratio=0.1)
    assert shipped.network == load_config().network and shipped.buffer == load_config().buffer
    assert shipped.env["v_min"] == 0.75  # a 400-step flight at the slowest command covers the corridor
    table = EnvConfig(**{**shipped.env, "action_mode": "discrete"}).discrete_table()
    assert table == ((1.0, 0.0), (1.0, 0.6), (1.0, -0.6))
    capped = TrainConfig.from_yaml(DEFAULT_CONFIG_PATH.parent / "make_train_alpha_cap.yaml")
    # the measured ceiling arm: make train's learner and only the ceiling more (docs/learner.md)
    assert capped.sac == dataclasses.replace(shipped.sac, max_alpha=0.1)
    assert dataclasses.replace(capped, sac=shipped.sac) == shipped


def _learning_rates(learner: Learner) -> dict[str, float]:
    return {name: opt.param_groups[0]["lr"] for name, (opt, _base) in learner.agent.optimizers().items()}


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_learning_rates_drop_once_from_the_first_passing_evaluation(small_config, algo):
    """learning.lr_after_pass: a failing evaluation changes nothing; the first pass scales every
    optimizer's rate before the next updates (not while some run); later passes and a resume keep it."""
    cfg = small_config.with_overrides({"algo": algo, "learning": {"lr_after_pass": 0.1}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    base = _learning_rates(learner)
    assert set(base) == ({"critic", "actor", "alpha"} if algo == "sac" else {"critic", "actor"})
    assert base["critic"] == cfg.sac.critic_lr and base["actor"] == cfg.sac.actor_lr
    _fill(learner, env, 8)
    assert not learner.note_evaluation(False) and _learning_rates(learner) == base
    assert learner.note_evaluation(True) and learner.lr_scale == 0.1
    assert _learning_rates(learner) == base  # nothing moves until the next batch of updates
    _fill(learner, env, 1, seed=40)
    assert _learning_rates(learner) == pytest.approx({k: v * 0.1 for k, v in base.items()})
    assert not learner.note_evaluation(True) and not learner.note_evaluation(False)  # once, latched
    assert learner.lr_scale == 0.1

    resumed = Learner.from_env(env, cfg)
    resumed.load_state_dict(learner.state_dict(include_buffers=False))
    assert resumed.lr_scale == 0.1
    assert _learning_rates(resumed) == pytest.approx({k: v * 0.1 for k, v in base.items()})

    plain = Learner.from_env(env, small_config)  # the default 1.0: a pass changes nothing
    assert not plain.note_evaluation(True) and plain.lr_scale == 1.0
    for bad in (0.0, 1.5):
        with pytest.raises(ConfigError, match="lr_after_pass"):
            small_config.with_overrides({"learning": {"lr_after_pass": bad}})


def test_clone_term_on_success_rows_from_the_first_passing_evaluation(small_config):
    """learning.clone_after_pass: before a pass the agent is plain SAC; the first pass swaps in the clone-term
    SAC before the next updates, with the same networks. Its clone term moves the actor and nothing else,
    only the success pool's rows carry it, and a resume keeps it."""
    from dacsac_trainer.sac_bc import OfflineSAC

    cfg = small_config.with_overrides({"learning": {"clone_after_pass": 0.5}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg, seed=3)
    _fill(learner, env, 8)
    for i in range(400):  # both pools, so that a batch has success rows
        if min(learner.pool.sizes().values()) > 0:
            break
        res = run_episode(env, lambda o: learner.act(o), seed=1000 + i)
        learner.observe_episode(res.transitions, res.success)
    assert min(learner.pool.sizes().values()) > 0, learner.pool.sizes()
    assert not learner.note_evaluation(False) and learner.clone_weight == 0.0
    assert "bc_mask" not in learner.sample_batch()
    assert learner.note_evaluation(True) and learner.clone_weight == 0.5
    assert type(learner.agent).__name__ == "SAC"  # nothing changes until the next batch of updates
    assert "clone term 0.5" in learner.after_pass_summary()
    before = _params(learner)
    _fill(learner, env, 1, seed=77)
    agent = learner.agent
    assert isinstance(agent, OfflineSAC) and agent.bc_weight == 0.5 and agent.online_from is None
    assert any(not torch.equal(a, b) for a, b in zip(before, _params(learner), strict=True))
    batch = learner.sample_batch()
    assert batch["bc_mask"].sum() == learner.pool.split(cfg.sac.batch_size)["success"] > 0
    assert not learner.note_evaluation(True)  # once, latched

    # the clone term acts on the actor alone: one update from the same state with and without it
    state = learner.state_dict(include_buffers=False)
    twins = []
    for weight in (0.5, 0.0):
        twin = Learner.from_env(env, cfg, seed=3)
        twin.load_state_dict(copy.deepcopy(state))  # the optimizer moments would be shared otherwise
        twin.agent.bc_weight = weight
        stats = twin.agent.update({k: v.clone() for k, v in batch.items()})
        twins.append((twin, stats))
    (cloned, s_on), (plain, s_off) = twins
    assert s_on["bc_loss"] > 0 and s_on["bc_weight"] == 0.5 and s_off["bc_weight"] == 0.0
    for name in ("critic", "actor"):
        same = all(torch.equal(a, b) for a, b in zip(getattr(cloned.agent, name).parameters(),
                                                     getattr(plain.agent, name).parameters(), strict=True))
        assert same == (name == "critic"), f"{name}: the clone term should move the actor only"

    resumed = Learner.from_env(env, cfg, seed=3)
    resumed.load_state_dict(learner.state_dict(include_buffers=False))
    assert isinstance(resumed.agent, OfflineSAC) and resumed.clone_weight == 0.5
    assert all(torch.equal(a, b) for a, b in zip(_params(resumed), _params(learner), strict=True))

    wrong = ((-0.1, {}), (float("nan"), {}), (0.5, {"algo": "td3"}), (0.5, {"action_mode": "discrete"}))
    for bad, extra in wrong:
        with pytest.raises(ConfigError, match="clone_after_pass"):
            small_config.with_overrides({"learning": {"clone_after_pass": bad}, **extra})


@pytest.mark.parametrize("action_mode", ["continuous", "discrete"])
def test_target_entropy_drops_once_from_the_first_passing_evaluation(small_config, action_mode):
    """learning.entropy_after_pass: the temperature's target moves to the configured entropy at the first
    pass (before the next updates), which lets the temperature fall faster than with the old target from
    the same state and batch; a resume and the clone-term agent keep it."""
    cfg = small_config.with_overrides({"action_mode": action_mode, "learning": {"entropy_after_pass": -4.0}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg, seed=5)
    start = learner.agent.target_entropy
    assert start == (-2.0 if action_mode == "continuous" else pytest.approx(0.5 * np.log(3)))
    _fill(learner, env, 8)
    assert not learner.note_evaluation(False) and learner.target_entropy is None
    assert learner.note_evaluation(True) and learner.target_entropy == -4.0
    assert learner.agent.target_entropy == start  # nothing moves until the next batch of updates
    assert "target entropy -4 nats" in learner.after_pass_summary()
    state = learner.state_dict(include_buffers=False)
    batch = learner.sample_batch()
    _fill(learner, env, 1, seed=60)
    assert learner.agent.target_entropy == -4.0
    assert not learner.note_evaluation(True)  # once, latched

    # one update from the same state and batch: the lower target gives the lower temperature
    alphas = []
    for target in (-4.0, start):
        twin = Learner.from_env(env, cfg, seed=5)
        twin.load_state_dict(copy.deepcopy(state))  # the optimizer moments would be shared otherwise
        twin.agent.target_entropy = target
        twin.agent.update({k: v.clone() for k, v in batch.items()})
        alphas.append(float(twin.agent.log_alpha.detach()))
    assert alphas[0] < alphas[1]

    resumed = Learner.from_env(env, cfg, seed=5)
    resumed.load_state_dict(learner.state_dict(include_buffers=False))
    assert resumed.target_entropy == -4.0 and resumed.agent.target_entropy == -4.0
    if action_mode == "continuous":  # with the clone term too: the swapped-in agent gets the target
        both = cfg.with_overrides({"learning": {"clone_after_pass": 0.5}})
        cloned = Learner.from_env(env, both, seed=5)
        cloned.load_state_dict(learner.state_dict(include_buffers=False))
        assert cloned.note_evaluation(True)
        cloned._apply_clone_weight()
        cloned._apply_target_entropy()
        assert type(cloned.agent).__name__ == "OfflineSAC" and cloned.agent.target_entropy == -4.0

    plain = Learner.from_env(env, small_config)  # the default None: a pass leaves the target alone
    assert not plain.note_evaluation(True) and plain.target_entropy is None
    for bad, extra in ((float("nan"), {}), ("low", {}), (True, {}), (-4.0, {"algo": "td3"})):
        with pytest.raises(ConfigError, match="entropy_after_pass"):
            small_config.with_overrides({"learning": {"entropy_after_pass": bad}, **extra})


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_temperature_ceiling_holds_alpha_where_the_entropy_target_would_raise_it(small_config, mode):
    """sac.max_alpha: with an entropy target no policy can reach (5 nats above any), every temperature
    step raises alpha; without a ceiling it climbs past its start, with one it stops at the ceiling
    and the optimizer's state still steps (the clip acts on log_alpha, not on the gradient)."""
    target = 5.0 + (math.log(3) if mode == "discrete" else 2.0)
    over = {"action_mode": mode, "sac": {"target_entropy": target, "alpha_lr": 0.2}}
    env = ToyCorridor()
    free = Learner.from_env(env, small_config.with_overrides(over))
    capped = Learner.from_env(env, small_config.with_overrides(
        {**over, "sac": {**over["sac"], "max_alpha": 0.12}}))
    for learner in (free, capped):
        _fill(learner, env, 6)
        assert learner.total_updates > 0
    assert free.agent.alpha > 0.12 * 1.5, free.agent.alpha  # what the ceiling is there to stop
    assert capped.agent.alpha == pytest.approx(0.12, rel=1e-6)
    for bad in (0.0, -1.0, float("nan"), 0.05, True, "0.2"):  # 0.05: below init_alpha 0.1
        with pytest.raises(ConfigError, match="max_alpha"):
            small_config.with_overrides({"sac": {"max_alpha": bad}})


def _flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in module.parameters()])


@pytest.mark.parametrize("mode", ["continuous", "discrete"])
def test_flight_average_moves_by_its_rate_and_is_what_flies_and_is_exported(small_config, mode):
    """sac.flight_ema: after every actor step the flight actor (own encoder copy) moves by exactly that
    rate toward the trained actor, computed here from the weights before and after one update; the
    exported payload and act() are the average's, not the trained actor's; a resume keeps it."""
    rate = 0.2
    cfg = small_config.with_overrides({"action_mode": mode, "sac": {"flight_ema": rate}})
    env = ToyCorridor()
    learner = Learner.from_env(env, cfg)
    agent = learner.agent
    assert agent.flight_actor is not agent.actor
    assert agent.flight_actor.encoder is not agent.critic.encoder  # not moved by critic steps
    _fill(learner, env, 8)
    batch = learner.sample_batch()
    before = _flat(agent.flight_actor)
    agent.update(batch)
    expected = (1 - rate) * before + rate * _flat(agent.actor)
    assert torch.allclose(_flat(agent.flight_actor), expected, atol=1e-6)
    assert not torch.allclose(_flat(agent.flight_actor), _flat(agent.actor), atol=1e-4)

    payload = Policy.from_weights(learner.actor_weights()[1])
    assert torch.allclose(_flat(payload.actor), _flat(agent.flight_actor))
    obs = env.reset(seed=3)[0]
    assert learner.act(obs, deterministic=True) == pytest.approx(payload.act(obs["depth"], obs["state"],
                                                                             deterministic=True))

    resumed = Learner.from_env(env, cfg)
    resumed.load_state_dict(learner.state_dict(include_buffers=False))
    assert torch.equal(_flat(resumed.agent.flight_actor), _flat(agent.flight_actor))
    assert torch.equal(_flat(resumed.agent.actor), _flat(agent.actor))


def test_without_a_flight_average_the_trained_actor_flies(small_config):
    learner = Learner.from_env(ToyCorridor(), small_config)
    assert small_config.sac.flight_ema is None and learner.agent.flight_actor is learner.agent.actor
    assert "flight_actor" not in learner.agent.state_dict()
    for bad in (0.0, -0.1, 1.5, True, "0.01"):
        with pytest.raises(ConfigError, match="flight_ema"):
            small_config.with_overrides({"sac": {"flight_ema": bad}})
    with pytest.raises(ConfigError, match="flight_ema"):
        small_config.with_overrides({"algo": "td3", "sac": {"flight_ema": 0.01}})

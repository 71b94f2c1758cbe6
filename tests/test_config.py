"""The config by section: roles, flat names, the JSON formats old and new, presets."""

import dataclasses
import json

import pytest

from snntd3_jax.checkpoints import read_config
from snntd3_jax.config import HOST, PRESETS, SECTIONS, STATIC, TRACED, HyperParams, TrainConfig
from tests.helpers import DATA


def test_every_field_lives_in_one_section_with_one_role():
    names = [f.name for cls in SECTIONS.values() for f in dataclasses.fields(cls)]
    assert len(names) == len(set(names)), "a flat name must name one field"
    assert {cls.ROLE for cls in SECTIONS.values()} == {STATIC, TRACED, HOST}
    # the traced section is exactly what the programs take as arrays
    assert [f.name for f in dataclasses.fields(SECTIONS["hyper"])] == [f.name for f in dataclasses.fields(HyperParams)]
    assert TrainConfig().fields_with_role(HOST)["seed"] == 0 and "num_envs" in TrainConfig().fields_with_role(STATIC)


def test_flat_names_reach_their_sections():
    config = TrainConfig.of(num_envs=1024, n_step=3, actor_lr=3e-4, seed=7, triton_gemm=False)
    assert (config.env.num_envs, config.td3.n_step, config.hyper.actor_lr, config.run.seed) == (1024, 3, 3e-4, 7)
    assert config.program.triton_gemm is False
    assert config.replace(seed=8).run.seed == 8 and config.run.seed == 7  # frozen: replace makes a new one
    assert TrainConfig.from_flat(config.flat()) == config
    with pytest.raises(ValueError, match="unknown config fields: learning_rate"):
        TrainConfig.of(learning_rate=1.0)


def test_the_json_round_trip_and_the_flat_format_of_earlier_runs():
    config = TrainConfig.of(**PRESETS["fast"], seed=3)
    assert TrainConfig.from_dict(json.loads(config.to_json())) == config
    # config.json as runs and policies wrote it before the sections (a stored file of that format)
    old = read_config(DATA / "config_flat_v1.json")
    flat = json.loads((DATA / "config_flat_v1.json").read_text())
    # fields added since take their defaults; the stored ones read back as they were
    assert set(old.flat()) - set(flat) == {"eval_gate", "eval_compile", "eval_actor", "chunk_loop"}
    assert (old.run.eval_gate, old.run.eval_actor) == (TrainConfig().run.eval_gate, "online")
    assert {k: v for k, v in old.flat().items() if k in flat} == flat
    # the stored file kept 250 iterations a chunk and 4 updates an iteration (the defaults of its day)
    assert old == config.replace(seed=0, iters_per_chunk=250, eval_actor="online", updates_per_iter=4)


@pytest.mark.parametrize("values, message", [
    ({"format": "snntd3_jax-config", "version": 9}, "version 9"),
    ({"format": "snntd3_jax-config", "version": 2, "env": {"hidden": 3}}, "unknown fields in config section 'env': hidden"),
    ({"format": "snntd3_jax-config", "version": 2, "motor": {}}, "unknown config sections: motor"),
    ({"format": "snntd3_jax-config", "version": 2, "env": []}, "must be an object"),
])
def test_malformed_configs_are_one_line_errors(values, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig.from_dict(values)


@pytest.mark.parametrize("field, value, message", [
    ("num_envs", 0, "num_envs must be >= 1"), ("gamma", 1.0, "gamma must be in"), ("tau", float("nan"), "finite"),
    ("critic_lr", -1e-3, "critic_lr must be > 0"), ("actor", "rnn", "actor must be one of snn, mlp"),
    ("critic_layer_norm", "yes", "true or false"), ("hidden", 2.5, "whole number"), ("stop_success", 1.5, "at most 1"),
    ("updates_per_iter", 3, "multiple of policy_delay"),
])
def test_each_section_checks_its_fields(field, value, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig.of(**{field: value})


def test_the_fast_preset_is_the_recipe_and_options_beside_it_win():
    from snntd3_jax.cli.train import build_parser, config_from_args

    config = config_from_args(build_parser().parse_args(["--preset", "fast", "--num-envs", "256"]))
    assert config.env.num_envs == 256 and config.td3.n_step == 3 and config.program.triton_gemm is False
    assert config.run.stop_confirm and config.run.stop_success == 0.96
    assert config_from_args(build_parser().parse_args([])) == TrainConfig()


@pytest.mark.parametrize("num_envs", [4, 256, 512, 1024, 2048, 4096])
def test_num_envs_alone_keeps_the_recipes_replay_ratio_and_chunk(num_envs):
    from snntd3_jax.cli.train import build_parser, config_from_args

    config = config_from_args(build_parser().parse_args(["--num-envs", str(num_envs)]))
    td3, chunk = config.td3, config.program.iters_per_chunk
    # 8 replays of each transition, or 16 where the actor's delay needs at least 2 updates (512 envs or fewer)
    assert td3.updates_per_iter * td3.batch_size == (8 if num_envs >= 1024 else 16) * num_envs
    assert td3.batch_size <= 4096
    assert td3.updates_per_iter % td3.policy_delay == 0 and chunk * num_envs == pytest.approx(102_400, rel=0.01)
    assert (td3.n_step, config.program.network_precision, config.run.stop_success) == (3, "default", 0.96)


def test_what_the_command_line_or_a_preset_sets_is_not_scaled():
    from snntd3_jax.cli.train import build_parser, config_from_args

    def config(*argv):
        return config_from_args(build_parser().parse_args(list(argv)))

    assert (config("--num-envs", "256").td3.batch_size, config("--num-envs", "256").td3.updates_per_iter) == (2048, 2)
    given = config("--num-envs", "256", "--batch-size", "1024")  # the updates follow the batch given
    assert (given.td3.batch_size, given.td3.updates_per_iter, given.program.iters_per_chunk) == (1024, 2, 400)
    assert config("--num-envs", "256", "--iters-per-chunk", "7").program.iters_per_chunk == 7
    design = config("--preset", "design", "--num-envs", "1024")  # a preset's own recipe stays as it is
    assert (design.td3.batch_size, design.td3.updates_per_iter, design.program.iters_per_chunk) == (1024, 8, 250)
    assert config("--preset", "fast", "--num-envs", "256").td3.batch_size == 2048  # fast is the defaults: it scales
    assert TrainConfig.of(num_envs=256).td3.batch_size == 4096  # the Python API takes fields as given
    assert config() == TrainConfig() == TrainConfig.of(**PRESETS["fast"])


def test_help_groups_the_options_by_section():
    from snntd3_jax.cli.train import SECTION_TITLES, build_parser

    parser = build_parser()
    titles = [g.title for g in parser._action_groups]
    for name, cls in SECTIONS.items():
        group = parser._action_groups[titles.index(SECTION_TITLES[name])]
        assert {a.dest for a in group._group_actions} == {f.name for f in dataclasses.fields(cls)}


def test_runs_score_the_target_actor_and_configs_from_before_keep_the_online_one():
    assert TrainConfig().run.eval_actor == "target"  # the defaults since 2026-12-24
    assert TrainConfig.of(**PRESETS["design"]).run.eval_actor == "online"  # the design's recipe
    stored = TrainConfig().to_dict()
    assert TrainConfig.from_dict(json.loads(json.dumps(stored))).run.eval_actor == "target"
    del stored["run"]["eval_actor"]  # a config.json written before the field existed
    assert TrainConfig.from_dict(stored).run.eval_actor == "online"
    assert TrainConfig.from_dict(stored).replace(eval_actor="target") == TrainConfig()

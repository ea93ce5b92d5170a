"""Expansion: deterministic order, resolved configs, stable hashes, run directories."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from minco_cli.runner import expand as expand_module
from minco_cli.runner.ablate import ablation
from minco_cli.runner.expand import config_hash, expand
from minco_cli.runner.overrides import CommandLineError
from minco_cli.runner.paths import REPO_ROOT, shipped_recipes
from minco_cli.runner.recipe import RecipeError, load_recipe
from minco_cli.trainer.presets import TABLE_II


@pytest.fixture
def unchecked_videos(monkeypatch: pytest.MonkeyPatch) -> None:
    """Video sources are taken as they are (for tests of paths and grids whose clips are not here)."""
    monkeypatch.setattr(expand_module, "check_video_source", lambda source: [])


def test_order_is_methods_tasks_seeds_axes_toggles(write_recipe) -> None:
    path = write_recipe("""
        methods: [minco, dreamer]
        tasks: [toy:reach]
        seeds: [3, 1]
        axes:
          kl.c: [0.1, 0.2]
        toggles: [tvd]
        """)
    jobs = expand(load_recipe(path)).jobs
    points = [(job.method, job.seed, job.variables["kl.c"]) for job in jobs]
    assert points[:4] == [("minco", 3, 0.1), ("minco-no-tvd", 3, 0.1), ("minco", 3, 0.2), ("minco-no-tvd", 3, 0.2)]
    assert points[4][1] == 1 and points[8][0] == "dreamer" and points[9][0] == "dreamer-tvd"
    assert len(jobs) == 16
    assert [job.hash for job in jobs] == [job.hash for job in expand(load_recipe(path)).jobs]


def test_configs_are_resolved_with_overrides_in_order(write_recipe) -> None:
    path = write_recipe("""
        name: layered
        methods:
          - minco
          - {preset: dreamer, name: dreamer-fn1, overrides: {kl.free_nats: 1.0}}
        tasks: [toy:reach]
        budget: {total_env_steps: 5000, eval_every_env_steps: 1000, batch_size: 8}
        overrides: {kl.c: 0.5}
        task_overrides:
          toy:reach: {kl.c: 0.25, schedule.batch_size: 4}
        """)
    minco, dreamer = expand(load_recipe(path)).jobs
    assert minco.config["schedule"]["total_env_steps"] == 5000
    assert minco.config["schedule"]["batch_size"] == 4  # the task's override beats the budget
    assert minco.config["kl"]["c"] == 0.25
    assert dreamer.config["kl"]["free_nats"] == 1.0 and dreamer.preset == "dreamer"
    assert dreamer.run_dir == f"layered/dreamer-fn1/toy_reach/seed0-{dreamer.hash[:8]}"


def test_hash_is_the_canonical_config_digest() -> None:
    from minco_cli.trainer.presets import resolve_config

    config = resolve_config("minco", "toy:reach", 0).to_dict()
    shuffled = dict(random.sample(list(config.items()), len(config)))
    assert config_hash(shuffled) == config_hash(config)
    assert config_hash({**config, "seed": 1}) != config_hash(config)


def test_hash_does_not_depend_on_where_the_checkout_is(write_recipe, monkeypatch, tmp_path: Path,
                                                       unchecked_videos: None) -> None:
    path = write_recipe("methods: [minco]\ntasks: [toy:reach]\nvideos: {train: ../clips}\n")
    here = expand(load_recipe(path)).jobs[0]
    elsewhere = tmp_path / "another" / "checkout"
    monkeypatch.setattr(expand_module, "REPO_ROOT", elsewhere)
    monkeypatch.setattr("minco_cli.runner.recipe.REPO_ROOT", elsewhere)
    there = expand(load_recipe(path)).jobs[0]
    assert there.config["env"]["videos"] == str(elsewhere.parent / "clips")
    assert here.config["env"]["videos"] == str(REPO_ROOT.parent / "clips")
    assert there.hash == here.hash


def test_videos_relative_to_the_recipe(write_recipe, tmp_path: Path, unchecked_videos: None) -> None:
    path = write_recipe("methods: [minco]\ntasks: [toy:reach]\nvideos: {train: clips, relative_to: recipe}\n")
    assert expand(load_recipe(path)).jobs[0].config["env"]["videos"] == str(tmp_path / "clips")


def test_duplicate_grid_points_are_merged(write_recipe) -> None:
    path = write_recipe("methods: [minco-no-tvd, minco, {preset: minco, name: again}]\ntasks: [toy:reach]\n")
    grid = expand(load_recipe(path))
    assert [job.method for job in grid.jobs] == ["minco-no-tvd", "minco"]
    assert grid.duplicates == 1


def test_a_random_job_is_not_repeated_for_each_value_of_a_setting_it_does_not_read(write_recipe) -> None:
    path = write_recipe("""
        methods: [minco, random]
        tasks: [toy:reach]
        seeds: [0, 1]
        axes:
          kl.a: [8.0e-5, 8.0e-4]
          env.time_limit: [100, 200]
        """)
    grid = expand(load_recipe(path))
    points = [(job.method, job.seed, job.variables) for job in grid.jobs]
    assert [point for point in points if point[0] == "minco"] == [
        ("minco", seed, {"kl.a": a, "env.time_limit": limit}) for seed in (0, 1) for a in (8e-5, 8e-4) for limit in (100, 200)
    ]
    # the random policy reads the episode length, not the KL schedule: one job per seed and length
    assert [point for point in points if point[0] == "random"] == [
        ("random", seed, {"env.time_limit": limit}) for seed in (0, 1) for limit in (100, 200)
    ]
    assert grid.duplicates == 4
    kept = next(job for job in grid.jobs if job.method == "random")
    assert kept.config["kl"]["a"] == 8e-5 and kept.hash == config_hash(kept.config)  # the first grid point's job, as hashed before


def test_seeds_may_be_a_count_a_range_or_a_list(write_recipe) -> None:
    for written, seeds in (("3", [0, 1, 2]), ("2-4", [2, 3, 4]), ("[7, 1]", [7, 1])):
        recipe = load_recipe(write_recipe(f"methods: [minco]\ntasks: [toy:reach]\nseeds: {written}\n"))
        assert recipe.spec.seeds == seeds, written


def test_ablation_derives_variants_with_the_recipe_settings(write_recipe) -> None:
    path = write_recipe("""
        name: base
        methods: [minco, dreamer]
        tasks: [toy:reach]
        seeds: 3
        budget: {total_env_steps: 2000, eval_every_env_steps: 1000}
        """)
    planned = ablation(load_recipe(path), ["simsiam", "tvd"], seeds=[0, 7])
    assert [(job.method, job.seed) for job in planned.variants.jobs] == [
        ("minco-no-simsiam", 0), ("minco-no-tvd", 0), ("minco-no-simsiam", 7), ("minco-no-tvd", 7)]
    assert all(job.config["schedule"]["total_env_steps"] == 2000 for job in planned.variants.jobs)
    assert [job.method for job in planned.base_jobs] == ["minco", "minco"]
    no_tvd = planned.variants.jobs[1].config["kl"]
    assert no_tvd["schedule"] == "constant"
    with pytest.raises(RecipeError, match="base method 'mico' is not in the recipe"):
        ablation(load_recipe(path), ["tvd"], base="mico")
    with pytest.raises(CommandLineError, match="^--drop tv: not a component; --drop \\(and --add\\) take one or more of simsiam, tvd, inv$"):
        ablation(load_recipe(path), ["tv"])
    with pytest.raises(CommandLineError, match="^--add lstm: not a component"):
        ablation(load_recipe(path), ["tvd"], add=["lstm"])
    with pytest.raises(CommandLineError, match="^nothing to ablate; --drop"):
        ablation(load_recipe(path), [])


def _load_shipped(path: Path):
    try:
        return expand(load_recipe(path))
    except RecipeError as error:
        if "unknown task id" in str(error):
            pytest.skip(f"{path.name}: its environment suite is not registered here ({error})")
        raise


@pytest.mark.parametrize("name", sorted(shipped_recipes()))
def test_shipped_recipes_expand(name: str, unchecked_videos: None) -> None:
    grid = _load_shipped(shipped_recipes()[name])
    assert grid.jobs and grid.duplicates == 0


def test_distracted_dmc_is_the_paper_grid(unchecked_videos: None) -> None:
    grid = _load_shipped(REPO_ROOT / "recipes" / "distracted_dmc.yaml")
    assert len(grid.jobs) == 6 * 3 * 5
    assert {job.config["schedule"]["total_env_steps"] for job in grid.jobs} == {1_000_000}
    walker_run = next(j for j in grid.jobs if j.task == "dmc_distracted:walker-run" and j.method == "minco")
    assert (walker_run.config["kl"]["a"], walker_run.config["kl"]["b"], walker_run.config["kl"]["c"]) == TABLE_II["walker-run"]


def test_ablation_recipes_share_jobs_with_the_paper_recipe(unchecked_videos: None) -> None:
    paper = {job.hash for job in _load_shipped(REPO_ROOT / "recipes" / "distracted_dmc.yaml").jobs}
    components = _load_shipped(REPO_ROOT / "ablations" / "minco_components.yaml").jobs
    assert {job.hash for job in components if job.method == "minco"} <= paper
    derived = ablation(load_recipe(REPO_ROOT / "recipes" / "distracted_dmc.yaml"), ["inv", "simsiam", "tvd"])
    toggled = {job.hash for job in components if job.method in ("minco-no-inv", "minco-no-simsiam", "minco-no-tvd")}
    assert {job.hash for job in derived.variants.jobs} == toggled


def test_quickstart_points_at_the_shared_clips() -> None:
    job = _load_shipped(REPO_ROOT / "recipes" / "quickstart.yaml").jobs[0]
    assert job.config["env"]["videos"] == str(REPO_ROOT.parent / "shared" / "data" / "videos" / "train")
    assert json.loads(json.dumps(job.to_dict())) == job.to_dict()


def test_unknown_task_suggests_close_task_ids(write_recipe) -> None:
    with pytest.raises(RecipeError) as caught:
        load_recipe(write_recipe("methods: [minco]\ntasks: [tyo:reach]\n"))
    assert "toy:reach" in str(caught.value)


def test_baselines_recipe_runs_the_extra_baselines_on_the_paper_grid(unchecked_videos: None) -> None:
    baselines = _load_shipped(REPO_ROOT / "recipes" / "baselines.yaml").jobs
    paper = _load_shipped(REPO_ROOT / "recipes" / "distracted_dmc.yaml").jobs
    assert len(baselines) == 4 * 6 * 5
    assert {job.method for job in baselines} == {"tia", "denoised-mdp", "iso-dream", "hrssm"}
    assert {(job.task, job.seed) for job in baselines} == {(job.task, job.seed) for job in paper}
    # the same environment and budget as the main table's runs, so the reports put them side by side
    assert {json.dumps(job.config["env"], sort_keys=True) for job in baselines} == {
        json.dumps(job.config["env"], sort_keys=True) for job in paper
    }
    assert {job.config["schedule"]["total_env_steps"] for job in baselines} == {1_000_000}


def test_fig5_recipe_logs_the_gradient_cosine_for_every_method(unchecked_videos: None) -> None:
    jobs = _load_shipped(REPO_ROOT / "ablations" / "fig5_conflict.yaml").jobs
    assert {job.method for job in jobs} == {"dreamer", "iso-dream", "tia", "denoised-mdp", "minco"}
    assert {job.task for job in jobs} == {"dmc_distracted:walker-walk"}
    assert all(job.config["diagnostics"]["grad_cosine_every"] > 0 for job in jobs)
